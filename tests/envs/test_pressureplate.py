"""PressurePlate with upstream's rules: layouts, API conformance, fidelity to upstream, the fixed bugs."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import sb3_maddpg.envs  # noqa: F401  (registers the ids)
from sb3_maddpg.envs.pressureplate import pressureplate_v0
from sb3_maddpg.envs.pressureplate.core import DOWN, LEFT, NOOP, RIGHT, UP
from sb3_maddpg.envs.pressureplate.layouts import (
    UPSTREAM_LINEAR,
    Layout,
    linear_layout,
    named_layout,
    upstream_linear_layout,
)
from sb3_maddpg.envs.pressureplate.rendering import PALETTE
from sb3_maddpg.envs.pressureplate.rewards import room_table, upstream_rewards
from sb3_maddpg.envs.pressureplate.sensors import pad_grid, window_size, windows

IDS = [f"sb3_maddpg/PressurePlate-linear-{n}p-v0" for n in (4, 5, 6)]
DELTAS = {UP: (0, -1), DOWN: (0, 1), LEFT: (-1, 0), RIGHT: (1, 0), NOOP: (0, 0)}


def make(**kwargs) -> pressureplate_v0.PressurePlateEnv:
    return pressureplate_v0.parallel_env(**kwargs)


def step_all(env, actions: list[int]):
    return env.step(dict(zip(env.possible_agents, actions, strict=True)))


# -- a plain transcription of upstream's rules, to check the port against ---------------------------
def reference_step(layout: Layout, pos: list, door_open: list, actions: list[int], order: list[int]):
    """Upstream's step (uoe-agents/pressureplate ``environment.py``), in plain Python, from a given order."""
    walls = set(layout.walls)
    for i in order:
        if actions[i] == NOOP:
            continue
        dx, dy = DELTAS[actions[i]]
        nx, ny = pos[i][0] + dx, pos[i][1] + dy
        if not (0 <= nx < layout.width and 0 <= ny < layout.height) or (nx, ny) in walls:
            continue
        if any((nx, ny) in door and not door_open[k] for k, door in enumerate(layout.doors)):
            continue
        if (nx, ny) in pos:
            continue
        pos[i] = (nx, ny)
    door_open = [pos[k] == plate for k, plate in enumerate(layout.plates)]
    boundaries = [*sorted({y for _, y in layout.walls}, reverse=True), -1]
    rewards = []
    for i, (x, y) in enumerate(pos):
        target = layout.goals[0] if i == len(pos) - 1 else layout.plates[i]
        room = next(k for k, b in enumerate(boundaries) if y > b)
        if room == i:
            rewards.append(-(abs(target[0] - x) + abs(target[1] - y)) / 10)
        else:
            rewards.append(-len(boundaries) + 1 + room)
    done = any(p == layout.goals[0] for p in pos)
    return pos, door_open, rewards, done


def reference_observation(env, include_walls: bool = False) -> np.ndarray:
    """Every agent's observation built from scratch from the current state (what upstream meant to do)."""
    w, m = env.world, env.window
    pos = w.pos
    agents = np.zeros((w.height, w.width))
    agents[pos[:, 1], pos[:, 0]] = 1
    plates = np.zeros((w.height, w.width))
    plates[w.plates[:, 1], w.plates[:, 0]] = 1
    layers = [agents, plates, w.closed_door_cells().astype(float), w.goal.astype(float)]
    padded = pad_grid(np.stack(layers), m, 0.0)
    if include_walls:
        padded = np.concatenate([padded, pad_grid(w.wall.astype(float), m, 1.0)[None]])
    cut = windows(padded, pos, m).reshape(len(pos), -1)
    return np.concatenate([cut, pos], axis=1).astype(np.float32)


# -- layouts ---------------------------------------------------------------------------------
@pytest.mark.parametrize("n_agents", [4, 5, 6])
def test_generator_reproduces_upstream_layouts(n_agents):
    upstream, generated = upstream_linear_layout(n_agents), linear_layout(n_agents)
    assert set(generated.walls) == set(upstream.walls)
    assert generated.doors == upstream.doors  # same cells, same door order (bottom first)
    assert generated.plates == upstream.plates
    assert generated.starts == upstream.starts
    assert generated.goals == upstream.goals == ((3, 1),)
    assert (generated.height, generated.width) == (4 * n_agents - 1, 9)
    assert named_layout(f"linear-{n_agents}p") == upstream


def test_upstream_tables_are_used_verbatim():
    layout = named_layout("linear-4p")
    assert layout.to_ascii() == [
        ".........",
        "...G.....",
        ".........",
        "######CC#",
        ".........",
        ".......3.",
        ".........",
        "##BB#####",
        ".........",
        "..2......",
        ".........",
        "######AA#",
        "....SS...",
        "....SS.1.",
        ".........",
    ]
    assert [list(s) for s in layout.starts] == UPSTREAM_LINEAR[4]["AGENTS"]


@pytest.mark.parametrize("n_agents", [2, 3, 7, 8, 12])
def test_generated_layouts_continue_the_pattern(n_agents):
    layout = named_layout(f"linear-{n_agents}p")
    assert layout.n_doors == n_agents - 1 and layout.n_starts == n_agents
    assert sorted({y for _, y in layout.walls}) == [3 + 4 * k for k in range(n_agents - 1)]
    assert not set(layout.starts) & set(layout.plates)
    env = make(layout=f"linear-{n_agents}p")
    obs, _ = env.reset(seed=0)
    assert len(obs) == n_agents and all(o.shape == (102,) for o in obs.values())


def test_layout_errors_are_clear():
    with pytest.raises(ValueError, match="linear-<n>p"):
        named_layout("spiral")
    with pytest.raises(ValueError, match="2 to 26 agents"):
        linear_layout(1)
    with pytest.raises(ValueError, match="both walls and plates"):
        Layout("bad", 3, 3, walls=((1, 1),), doors=(((0, 1),),), plates=((1, 1),), goals=((0, 0),), starts=((2, 2),))
    with pytest.raises(ValueError, match="outside"):
        Layout("bad", 2, 2, walls=(), doors=(), plates=(), goals=((5, 5),), starts=((0, 0),))
    with pytest.raises(ValueError, match="unknown symbol"):
        Layout.from_ascii("bad", ["S?G"])
    assert Layout.from_ascii("t", Layout.from_ascii("t", ["#A#", "S1G"]).to_ascii()).to_ascii() == ["#A#", "S1G"]


# -- API conformance --------------------------------------------------------------------------
@pytest.mark.parametrize("layout", ["linear-4p", "linear-6p"])
def test_pettingzoo_parallel_api(layout):
    parallel_api_test(make(layout=layout), num_cycles=200)


def test_pettingzoo_seed_and_aec_api():
    parallel_seed_test(lambda: make(layout="linear-4p"), num_cycles=200)
    api_test(pressureplate_v0.env(), num_cycles=50)


def test_spaces_are_cached_and_observations_fit():
    env = make(include_walls=True)
    obs, _ = env.reset(seed=1)
    for agent in env.possible_agents:
        assert env.observation_space(agent) is env.observation_space(agent)
        assert env.action_space(agent) is env.action_space(agent)
        assert env.observation_space(agent).shape == (5 * 25 + 2,)
        assert obs[agent].dtype == np.float32 and env.observation_space(agent).contains(obs[agent])


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_ids(env_id):
    env = gymnasium.make(env_id)
    n = int(env_id.split("-")[2][:-1])
    assert env.observation_space.shape == (n, 102)
    obs, info = env.reset(seed=0)
    assert info["metrics"]["success"] == 0.0
    obs, reward, _, _, info = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs) and isinstance(reward, float)
    assert set(info["metrics"]) >= {"success", "episode_length", "agents_in_goal"}
    assert info["metrics"]["episode_length"] == 1.0


def test_gymnasium_and_sb3_check_env():
    env = gymnasium.make(IDS[0])
    gym_check_env(env.unwrapped)
    sb3_check_env(env.unwrapped)


def test_pettingzoo_registry():
    import pettingzoo

    if not hasattr(pettingzoo, "make"):
        pytest.skip("this PettingZoo has no registry")
    env = pettingzoo.make("parallel", IDS[1])
    assert len(env.possible_agents) == 5


# -- fidelity to upstream ---------------------------------------------------------------------
@pytest.mark.parametrize("layout", ["linear-4p", "linear-5p"])
def test_dynamics_and_rewards_match_upstream(layout):
    """Random play: positions, doors, rewards and the episode end equal upstream's for the same move order."""
    env = make(layout=layout, max_cycles=None)
    rng = np.random.default_rng(3)
    order_mattered = door_opened = 0
    for episode in range(3):
        env.reset(seed=episode)
        pos, door_open = env.world.xy(), [False] * env.layout.n_doors
        for _ in range(150):
            # Agents mostly head up, so doors, plates and the goal all come into play.
            actions = rng.choice(5, size=env.n_agents, p=[0.4, 0.1, 0.2, 0.2, 0.1]).tolist()
            _, rewards, terms, _, _ = step_all(env, actions)
            reversed_order = reference_step(env.layout, list(pos), door_open, actions, env.last_order[::-1])[0]
            pos, door_open, ref_rewards, done = reference_step(env.layout, pos, door_open, actions, env.last_order)
            order_mattered += reversed_order != pos
            door_opened += any(door_open)
            assert env.world.xy() == pos
            assert env.world.door_open == door_open
            assert list(rewards.values()) == pytest.approx(ref_rewards)
            assert all(terms.values()) == done
            if done:
                break
    assert order_mattered > 0 and door_opened > 0  # the order and the doors were put to the test


def test_rewards_hand_computed():
    layout = named_layout("linear-4p")
    rooms = room_table(layout.height, [3, 7, 11])
    assert rooms[14] == rooms[12] == 0 and rooms[11] == 1 and rooms[8] == 1 and rooms[4] == 2 and rooms[0] == 3
    positions = [(5, 13), (2, 12), (2, 9), (3, 2)]
    targets = [(7, 13), (2, 9), (7, 5), (3, 1)]
    pos_rooms = [rooms[y] for _, y in positions]
    # agent 0 in its room: -2/10; agent 1 in room 0: 0 - 3; agent 2 in room 1: 1 - 3; agent 3 in its room: -1/10.
    assert upstream_rewards(positions, targets, pos_rooms, 4) == pytest.approx([-0.2, -3.0, -2.0, -0.1])
    # README: minus the rooms between the agent and its target's room.
    assert upstream_rewards(positions, targets, pos_rooms, 4, "readme") == pytest.approx([-0.2, -1.0, -1.0, -0.1])
    with pytest.raises(ValueError, match="reward_version"):
        upstream_rewards(positions, targets, pos_rooms, 4, "paper")


def test_readme_reward_option():
    env = make(reward_version="readme", shuffle_starts=False)
    env.reset(seed=0)
    _, rewards, *_ = step_all(env, [NOOP] * 4)
    # Starts (5,13), (5,12), (4,13), (4,12): agent 0 is 2 from its plate; agents 1-3 are 1, 2, 3 rooms away.
    assert list(rewards.values()) == pytest.approx([-0.2, -1.0, -2.0, -3.0])


# -- the fixed upstream bugs ------------------------------------------------------------------
def test_agents_layer_follows_the_agents():
    """Upstream never redrew the agents layer after reset: it kept showing the start cells."""
    env = make(shuffle_starts=False)
    obs, _ = env.reset(seed=0)
    start_obs = reference_observation(env)
    np.testing.assert_array_equal(np.stack(list(obs.values())), start_obs)
    obs, *_ = step_all(env, [RIGHT, UP, LEFT, LEFT])  # agent 1 is blocked by the wall above it
    assert env.world.xy() == [(6, 13), (5, 12), (3, 13), (3, 12)]
    np.testing.assert_array_equal(np.stack(list(obs.values())), reference_observation(env))
    agents_layer = np.stack(list(obs.values()))[:, :25]
    assert (agents_layer[:, 12] == 1).all()  # every agent sees itself at the window's centre
    # Upstream's layer still held the start cells: seen from the new cells, it differs.
    stale = reference_observation_with_agents_at(env, env.world.starts)
    assert not np.array_equal(agents_layer, stale)


def reference_observation_with_agents_at(env, cells: np.ndarray) -> np.ndarray:
    """The observation from the current cells if the agents layer still showed ``cells`` (upstream's bug)."""
    w, m = env.world, env.window
    agents = np.zeros((w.height, w.width))
    agents[cells[:, 1], cells[:, 0]] = 1
    return windows(pad_grid(agents[None], m, 0.0), w.pos, m).reshape(w.n_agents, -1)


def test_doors_layer_shows_open_doors():
    """Upstream's doors layer read 1 on door cells whether the door was open or not."""
    env = make(shuffle_starts=False, max_cycles=None)
    env.reset(seed=0)
    # Agent 0 on plate 0 (7, 13) opens door 0 at (6, 11), (7, 11); agent 1 stands below the door.
    env.world.set_state([(7, 13), (6, 12), (4, 13), (4, 12)])
    obs, *_ = step_all(env, [NOOP] * 4)
    assert env.world.door_open == [True, False, False]
    doors_layer = obs["agent_1"][50:75].reshape(5, 5)  # agent 1 at (6, 12): the door row is the window's row 1
    assert doors_layer[1, 2] == 0.0 and doors_layer[1, 3] == 0.0
    step_all(env, [LEFT, NOOP, NOOP, NOOP])  # agent 0 steps off: the door closes at once
    obs, *_ = step_all(env, [NOOP] * 4)
    doors_layer = obs["agent_1"][50:75].reshape(5, 5)
    assert env.world.door_open == [False, False, False]
    assert doors_layer[1, 2] == 1.0 and doors_layer[1, 3] == 1.0
    np.testing.assert_array_equal(np.stack(list(obs.values())), reference_observation(env))


def test_include_walls_adds_the_walls_layer():
    """Upstream computed a walls layer but left it out of the observation."""
    env = make(include_walls=True, shuffle_starts=False)
    obs, _ = env.reset(seed=0)
    assert env.layer_names == ("agents", "plates", "doors", "goal", "walls")
    np.testing.assert_array_equal(np.stack(list(obs.values())), reference_observation(env, include_walls=True))
    walls = obs["agent_0"][100:125].reshape(5, 5)  # agent 0 at (5, 13): wall row y = 11 is window row 0
    np.testing.assert_array_equal(walls[0], [1, 1, 1, 0, 0])  # (3..5, 11) walls, (6, 7) the door
    np.testing.assert_array_equal(walls[4], [1, 1, 1, 1, 1])  # y = 15 is beyond the grid: reads as wall
    assert make().observation_space("agent_0").shape == (102,)


def test_seeded_rng_drives_move_order_and_starts():
    """Upstream drew both from the unseeded global np.random (and carried the order over resets)."""

    def rollout(seed, global_seed):
        np.random.seed(global_seed)  # the legacy global generator must not matter
        env = make()
        env.reset(seed=seed)
        starts = env.world.xy()
        orders = []
        for _ in range(20):
            step_all(env, [UP, LEFT, RIGHT, DOWN])
            orders.append(tuple(env.last_order))
        return starts, orders, env.world.xy()

    assert rollout(7, 0) == rollout(7, 1)
    starts = {tuple(rollout(seed, 0)[0]) for seed in range(8)}
    assert len(starts) > 1  # different seeds give different start permutations
    orders = {o for seed in range(3) for o in rollout(seed, 0)[1]}
    assert len(orders) > 6  # the order is shuffled every step


def test_env_does_not_touch_global_numpy_rng():
    # The legacy global generator, on purpose: the env must leave it alone.
    np.random.seed(123)
    expected = np.random.random()
    np.random.seed(123)
    env = make()
    env.reset(seed=0)
    for _ in range(30):
        step_all(env, [UP, UP, LEFT, RIGHT])
    env.reset()
    assert np.random.random() == expected


def test_move_order_decides_contested_cells():
    """Two agents stepping into one cell: whoever moves first gets it, and both outcomes occur."""
    env = make(shuffle_starts=False, max_cycles=None)
    winners = set()
    for seed in range(20):
        env.reset(seed=seed)
        env.world.set_state([(2, 13), (4, 13), (6, 14), (8, 14)])
        step_all(env, [RIGHT, LEFT, NOOP, NOOP])  # both want (3, 13)
        xy = env.world.xy()
        assert (3, 13) in xy[:2] and sum(p == (3, 13) for p in xy) == 1
        winners.add(0 if xy[0] == (3, 13) else 1)
        first = env.last_order.index(0) < env.last_order.index(1)
        assert (xy[0] == (3, 13)) == first
    assert winners == {0, 1}


# -- hand-built door and blocking scenarios ---------------------------------------------------------
def test_blocked_moves():
    env = make(shuffle_starts=False, max_cycles=None)
    env.reset(seed=0)
    # agent 0 under a wall, agent 1 under closed door 0, agent 2 next to agent 3, agent 3 at the left edge.
    env.world.set_state([(3, 12), (6, 12), (1, 14), (0, 14)])
    step_all(env, [UP, UP, LEFT, LEFT])
    assert env.world.xy() == [(3, 12), (6, 12), (1, 14), (0, 14)]
    step_all(env, [DOWN, DOWN, UP, DOWN])  # free moves, and the bottom edge for agent 3
    assert env.world.xy() == [(3, 13), (6, 13), (1, 13), (0, 14)]


def test_door_opens_while_its_agent_stands_on_its_plate():
    env = make(shuffle_starts=False, max_cycles=None)
    env.reset(seed=0)
    env.world.set_state([(6, 13), (6, 12), (2, 14), (1, 14)])
    step_all(env, [NOOP, UP, NOOP, NOOP])  # door 0 closed: agent 1 cannot enter (6, 11)
    assert env.world.xy()[1] == (6, 12)
    step_all(env, [RIGHT, NOOP, NOOP, NOOP])  # agent 0 onto plate 0
    assert env.world.door_open[0]
    step_all(env, [NOOP, UP, NOOP, NOOP])  # now agent 1 walks into the doorway
    assert env.world.xy()[1] == (6, 11)
    step_all(env, [LEFT, NOOP, NOOP, NOOP])  # agent 0 steps off: the door closes at once ...
    assert not env.world.door_open[0] and env.world.xy()[1] == (6, 11)  # ... and agent 1 stays in the doorway
    step_all(env, [NOOP, UP, NOOP, NOOP])  # and may walk out of it
    assert env.world.xy()[1] == (6, 10)
    # Only agent k opens door k: agent 2 on plate 0 does nothing.
    env.world.set_state([(0, 13), (6, 12), (7, 13), (1, 14)])
    assert env.world.door_open == [False, False, False]


def test_goal_ends_the_episode_with_success():
    env = make(shuffle_starts=False, max_cycles=None)
    env.reset(seed=0)
    env.world.set_state([(7, 13), (2, 9), (7, 5), (3, 2)])
    _, rewards, terms, truncs, infos = step_all(env, [NOOP, NOOP, NOOP, UP])
    assert env.world.xy()[3] == (3, 1)
    assert all(terms.values()) and not any(truncs.values()) and env.agents == []
    assert infos["agent_0"]["metrics"] == {
        "success": 1.0,
        "episode_length": 1.0,
        "agents_in_goal": 1.0,
        "doors_open": 3.0,
        "furthest_room": 3.0,
    }
    assert list(rewards.values()) == pytest.approx([0.0, 0.0, 0.0, 0.0])  # everyone on target
    with pytest.raises(RuntimeError, match="reset"):
        step_all(env, [NOOP] * 4)


def test_time_limit_truncates():
    env = make(max_cycles=3)
    env.reset(seed=0)
    for t in range(3):
        _, _, terms, truncs, infos = step_all(env, [NOOP] * 4)
        assert not any(terms.values()) and all(truncs.values()) == (t == 2)
    assert infos["agent_0"]["metrics"]["success"] == 0.0 and env.agents == []
    assert make().max_cycles == 500


def test_bad_actions_are_rejected_clearly():
    env = make()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="missing"):
        env.step({"agent_0": 0})
    with pytest.raises(ValueError, match="0-4"):
        step_all(env, [0, 1, 2, 7])
    with pytest.raises(ValueError, match="reward_version"):
        make(reward_version="paper")


def test_render_rgb_array_headless():
    env = make(render_mode="rgb_array", shuffle_starts=False)
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.shape == (15 * 24, 9 * 24, 3)
    x, y = env.world.xy()[2]
    np.testing.assert_array_equal(frame[y * 24 + 12, x * 24 + 12], PALETTE[2])
    assert make().render() is None


def test_window_size_matches_upstream():
    assert [window_size(r) for r in (1, 2, 3, 4, 5, 6)] == [1, 3, 3, 5, 5, 7]
    env = make(sensor_range=6)
    assert env.observation_space("agent_0").shape == (4 * 49 + 2,)
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(np.stack(list(obs.values())), reference_observation(env))


def test_global_state_option():
    env = make(global_state=True)
    env.reset(seed=0)
    state = env.state()
    assert env.state_space.contains(state) and state.shape == (4 * 2 + 3 + 3,)
    assert not hasattr(make(), "state_space")
