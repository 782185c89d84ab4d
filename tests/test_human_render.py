"""render_mode="human": every env shows its rgb_array frames in a window, headless here (SDL's dummy driver)."""

import gymnasium as gym
import numpy as np
import pygame
import pytest

from sb3_maddpg.envs import env_ids, rendering


@pytest.fixture(autouse=True)
def headless(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")


def window_pixels() -> np.ndarray:
    return pygame.surfarray.array3d(pygame.display.get_surface()).swapaxes(0, 1)


@pytest.mark.parametrize("env_id", env_ids())
def test_the_window_shows_each_new_state_once(env_id):
    human, frames = gym.make(env_id, render_mode="human"), gym.make(env_id, render_mode="rgb_array")
    assert "human" in human.metadata["render_modes"]
    window = human.unwrapped.par_env._window
    human.reset(seed=3)
    frames.reset(seed=3)
    assert window.frames_shown == 1  # Gymnasium's human mode draws without render()
    actions = np.stack([human.action_space.sample() for _ in range(2)])
    for action in actions:
        human.step(action)
        frames.step(action)
        assert human.render() is None  # rl-zoo3's enjoy calls it after each step: the state is on screen already
    assert window.frames_shown == 3
    np.testing.assert_array_equal(window_pixels(), frames.render())  # the rgb_array frame of the same state
    human.close()
    assert pygame.display.get_surface() is None


def test_no_visible_display_is_said_at_once(monkeypatch):
    monkeypatch.delenv("SDL_VIDEODRIVER")
    monkeypatch.setattr(pygame.display, "get_driver", lambda: "offscreen")  # what SDL picks without a display
    with pytest.warns(UserWarning, match="found no display .* record_video"):
        gym.make("sb3_maddpg/SimpleSpread-v0", render_mode="human")


def test_a_display_that_cannot_open_names_the_headless_ways(monkeypatch):
    def fail() -> None:
        raise pygame.error("No available video device")

    monkeypatch.setattr(pygame.display, "init", fail)
    with pytest.raises(RuntimeError, match="no display .*render_mode='rgb_array'.*SDL_VIDEODRIVER=dummy"):
        rendering.HumanWindow("test")


def test_unknown_render_modes_are_refused():
    for env_id in ("sb3_maddpg/SimpleSpread-v0", "sb3_maddpg/RoverDomain-v0", "sb3_maddpg/PressurePlateTimed-v0"):
        with pytest.raises(ValueError, match="render_mode must be None or one of"):
            gym.make(env_id, render_mode="ansi")
