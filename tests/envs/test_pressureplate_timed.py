"""The PressurePlate report's timed variant: layout, timers, blocking, success, shaped rewards, API conformance."""

from __future__ import annotations

from collections import deque

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import sb3_maddpg.envs  # noqa: F401  (registers the ids)
from sb3_maddpg.envs.pressureplate import pressureplate_timed_v0
from sb3_maddpg.envs.pressureplate.core import ACTION_DELTAS, DOWN, LEFT, NOOP, RIGHT, UP
from sb3_maddpg.envs.pressureplate.geometry import goal_distance
from sb3_maddpg.envs.pressureplate.layouts import TIMED_MAP, timed_layout
from sb3_maddpg.envs.pressureplate.rewards import TimedRewardWeights, timed_reward_terms, weighted_sum
from sb3_maddpg.envs.pressureplate.sensors import (
    CODE_AGENT,
    CODE_CLOSED_DOOR,
    CODE_EMPTY,
    CODE_GOAL,
    CODE_OPEN_DOOR,
    CODE_PLATE,
    CODE_WALL,
)

ENV_ID = "sb3_maddpg/PressurePlateTimed-v0"
PLATE_1, PLATE_2 = (4, 22), (11, 14)
#: A small map for reward tests: agent 0 holds plate 1 (3 steps); agent 1 presses nothing.
SMALL_MAP = ("GGGGG", ".....", "##A##", ".....", "1.SS.")
SMALL_ACCESS = ((0, 3), (None, 0))


def make(**kwargs) -> pressureplate_timed_v0.PressurePlateTimedEnv:
    kwargs.setdefault("shuffle_starts", False)
    return pressureplate_timed_v0.parallel_env(**kwargs)


def step_all(env, actions: list[int]):
    return env.step(dict(zip(env.possible_agents, actions, strict=True)))


# -- the layout ------------------------------------------------------------------------------
def test_default_layout_is_the_reports_28x14_with_two_plate_door_pairs():
    layout = timed_layout()
    assert (layout.height, layout.width) == (28, 14) and len(TIMED_MAP) == 28
    assert layout.n_doors == 2 and layout.plates == (PLATE_1, PLATE_2) and layout.n_starts == 4
    assert all(y == 18 for _, y in layout.doors[0]) and all(y == 9 for _, y in layout.doors[1])
    assert set(layout.goals) == {(x, y) for x in range(14) for y in range(3)}
    env = make()
    # The far side of each door is the one nearer the goal.
    assert env.regions[17, 5] == env.far_side[0] and env.regions[8, 5] == env.far_side[1]


@pytest.mark.parametrize(("plate", "door", "long_hold", "short_hold"), [(PLATE_1, 0, 12, 5), (PLATE_2, 1, 17, 5)])
def test_only_the_long_holder_can_get_through_its_own_door(plate, door, long_hold, short_hold):
    """The plates sit so that the path from plate to doorway fits the long hold and not the short one."""
    layout = timed_layout()
    wall = np.zeros((28, 14), dtype=bool)
    for x, y in layout.walls:
        wall[y, x] = True
    doorway = np.zeros_like(wall)
    for x, y in layout.doors[door]:
        doorway[y, x] = True
    moves = goal_distance(wall, doorway)[plate[1], plate[0]]  # moves from the plate into the doorway
    # The first move steps off the plate; the remaining ones must happen while the countdown runs.
    assert short_hold < moves - 1 <= long_hold - 3  # and the long holder has some slack


# -- API conformance --------------------------------------------------------------------------
def test_pettingzoo_apis():
    parallel_api_test(pressureplate_timed_v0.parallel_env(), num_cycles=200)
    parallel_seed_test(pressureplate_timed_v0.parallel_env, num_cycles=200)
    api_test(pressureplate_timed_v0.env(), num_cycles=50)


def test_gymnasium_id_and_check_env():
    env = gymnasium.make(ENV_ID)
    assert env.observation_space.shape == (4, 28)
    gym_check_env(env.unwrapped)
    sb3_check_env(env.unwrapped)
    env.reset(seed=0)
    _, _, _, _, info = env.step(env.action_space.sample())
    assert set(info["metrics"]) == {"success", "episode_length", "agents_in_goal", "doors_open", "doors_passed"}


def test_observation_is_one_coded_layer_then_y_x_and_hold():
    env = make(max_cycles=None)
    obs, _ = env.reset(seed=0)
    assert all(o.shape == (5 * 5 + 3,) for o in obs.values())
    # agent 0 beside plate 2, agent 1 below door A, the others on the start row.
    env.world.set_state([(10, 14), (11, 19), (8, 26), (9, 26)])
    obs, *_ = step_all(env, [NOOP] * 4)
    window = obs["agent_0"][:25].reshape(5, 5)  # centred on (10, 14)
    assert window[2, 2] == CODE_AGENT and window[2, 3] == CODE_PLATE and window[0, 0] == CODE_EMPTY
    assert obs["agent_0"][25:].tolist() == [14, 10, 5]  # y, x, agent 0's hold
    window = obs["agent_1"][:25].reshape(5, 5)  # centred on (11, 19): door A at y = 18, x = 10..12
    assert window[1, 1:4].tolist() == [CODE_CLOSED_DOOR] * 3 and window[1, 0] == CODE_WALL
    assert window[1, 4] == CODE_WALL and obs["agent_1"][-1] == 12
    assert [o[-1] for o in obs.values()] == [5, 12, 17, 5]
    env.world.set_state([PLATE_1, (11, 19), (12, 1), (9, 26)])  # agent 0 opens door A; agent 2 in the goal
    obs, *_ = step_all(env, [NOOP] * 4)
    assert obs["agent_1"][:25].reshape(5, 5)[1, 1:4].tolist() == [CODE_OPEN_DOOR] * 3
    top = obs["agent_2"][:25].reshape(5, 5)  # (12, 1): rows -1..3, columns 10..14
    assert top[0].tolist() == [CODE_WALL] * 5 and top[:, 4].tolist() == [CODE_WALL] * 5
    assert top[1, 0] == CODE_GOAL and top[4, 0] == CODE_EMPTY
    space = env.observation_space("agent_0")
    assert all(space.contains(o) for o in obs.values())


# -- timers ----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("agent", "plate", "hold"), [(0, PLATE_1, 5), (1, PLATE_1, 12), (2, PLATE_2, 17), (3, PLATE_2, 5)]
)
def test_door_closes_exactly_after_the_agents_hold(agent, plate, hold):
    env = make(max_cycles=None)
    door = 0 if plate == PLATE_1 else 1
    env.reset(seed=0)
    others = iter([(0, 27), (1, 27), (2, 27), (3, 27)])
    env.world.set_state([plate if i == agent else next(others) for i in range(4)])
    step_all(env, [NOOP] * 4)
    assert env.world.door_open[door] and env.world.pressing[agent] == door
    actions = [NOOP] * 4
    actions[agent] = DOWN
    step_all(env, actions)  # steps off at step t: the door stays open after t .. t + hold - 1
    assert env.world.pressing[agent] == -1
    for _ in range(hold - 1):
        assert env.world.door_open[door]
        step_all(env, [NOOP] * 4)
    assert env.world.door_open[door]
    step_all(env, [NOOP] * 4)  # step t + hold
    assert not env.world.door_open[door] and env.world.door_open == [False, False]


@pytest.mark.parametrize("wait", [12, 13])
def test_the_holder_gets_exactly_hold_moves_through_the_door(wait):
    """Agent 1 (hold 12) steps off; a move into the doorway succeeds on the 12th step after, not the 13th."""
    env = make(max_cycles=None)
    env.reset(seed=0)
    env.world.set_state([(10, 19), PLATE_1, (0, 27), (1, 27)])
    step_all(env, [NOOP, RIGHT, NOOP, NOOP])  # agent 1 steps off plate 1
    for _ in range(wait - 1):
        step_all(env, [NOOP] * 4)
    step_all(env, [UP, NOOP, NOOP, NOOP])  # agent 0 tries the doorway on step `wait` after stepping off
    assert (env.world.xy()[0] == (10, 18)) == (wait <= 12)


def test_pressing_by_an_agent_without_access_does_nothing():
    env = make(max_cycles=None)
    env.reset(seed=0)
    env.world.set_state([(0, 27), (1, 27), PLATE_1, PLATE_2])  # agent 2 on plate 1, agent 3 on plate 2
    step_all(env, [NOOP] * 4)
    assert env.world.door_open == [False, True] and env.world.pressing == [-1, -1, -1, 1]


# -- blocking --------------------------------------------------------------------------------
def test_moves_into_closed_doors_walls_agents_and_edges_are_blocked():
    env = make(max_cycles=None)
    env.reset(seed=0)
    env.world.set_state([(11, 19), (5, 19), (7, 27), (8, 27)])
    step_all(env, [UP, UP, RIGHT, DOWN])  # closed door, wall, agent 3, bottom edge
    assert env.world.xy() == [(11, 19), (5, 19), (7, 27), (8, 27)]
    env.world.set_state([PLATE_1, (11, 19), (0, 19), (13, 19)])  # agent 0 opens door A
    step_all(env, [NOOP, UP, LEFT, RIGHT])  # the doorway is open; the side edges block
    assert env.world.xy() == [PLATE_1, (11, 18), (0, 19), (13, 19)]


def test_an_agent_caught_in_a_closing_doorway_stays_and_walks_out():
    env = make(max_cycles=None)
    env.reset(seed=0)
    env.world.set_state([PLATE_1, (11, 18), (0, 27), (1, 27)])  # agent 1 in door A, held open by agent 0
    step_all(env, [DOWN, NOOP, NOOP, NOOP])
    for _ in range(5):
        step_all(env, [NOOP] * 4)
    assert not env.world.door_open[0] and env.world.xy()[1] == (11, 18)
    step_all(env, [NOOP, UP, NOOP, NOOP])
    assert env.world.xy()[1] == (11, 17)


# -- success ---------------------------------------------------------------------------------
def test_success_needs_all_agents_in_the_goal_zone():
    env = make(max_cycles=None)
    env.reset(seed=0)
    env.world.set_state([(0, 0), (5, 1), (13, 2), (6, 3)])
    _, rewards, terms, _, infos = step_all(env, [NOOP] * 4)
    assert not any(terms.values()) and infos["agent_0"]["metrics"]["agents_in_goal"] == 3.0
    assert infos["agent_0"]["metrics"]["success"] == 0.0
    _, rewards, terms, truncs, infos = step_all(env, [NOOP, NOOP, NOOP, UP])
    assert all(terms.values()) and not any(truncs.values()) and env.agents == []
    assert infos["agent_3"]["metrics"]["success"] == 1.0
    assert env.last_reward_terms["success"] == [1.0] * 4
    w = TimedRewardWeights()
    assert rewards["agent_0"] == pytest.approx(w.in_goal + w.success)  # no time penalty in the goal


def test_time_limit():
    env = make(max_cycles=2)
    env.reset(seed=0)
    step_all(env, [NOOP] * 4)
    _, _, terms, truncs, infos = step_all(env, [NOOP] * 4)
    assert all(truncs.values()) and not any(terms.values()) and infos["agent_0"]["metrics"]["success"] == 0.0


def shortest_step(env, agent: int, goal: tuple[int, int]) -> int:
    """The first action of a shortest path for ``agent`` to ``goal`` around walls, closed doors and agents."""
    w = env.world
    blocked = w.wall | w.closed_door_cells()
    for i, (x, y) in enumerate(w.xy()):
        if i != agent:
            blocked[y, x] = True
    start = w.xy()[agent]
    first = {start: NOOP}
    queue = deque([start])
    while queue:
        cell = queue.popleft()
        if cell == goal:
            return first[cell]
        for action in (UP, DOWN, LEFT, RIGHT):
            dx, dy = ACTION_DELTAS[action]
            nxt = (cell[0] + dx, cell[1] + dy)
            if 0 <= nxt[0] < w.width and 0 <= nxt[1] < w.height and not blocked[nxt[1], nxt[0]] and nxt not in first:
                first[nxt] = action if cell == start else first[cell]
                queue.append(nxt)
    raise AssertionError(f"agent {agent} has no path from {start} to {goal}")


def test_the_default_map_is_solvable_within_the_time_limit():
    """Scripted play: agent 1 holds plate 1 while the others pass door A, then runs through itself
    before its 12 steps are up; agent 2 does the same on plate 2 (17 steps) for door B."""
    env = make()
    env.reset(seed=0)
    plan = [
        (1, PLATE_1),
        (2, PLATE_2), (0, (0, 10)), (3, (0, 11)),
        (1, (1, 11)),  # agent 1 leaves its plate and gets through door A on its countdown
        (0, (0, 0)), (3, (1, 0)), (1, (2, 0)),
        (2, (3, 2)),  # agent 2 leaves plate 2 and gets through door B on its countdown
    ]  # fmt: skip
    total = 0.0
    passes_with_countdown = 0
    for agent, goal in plan:
        while env.agents and env.world.xy()[agent] != goal:
            actions = [NOOP] * 4
            actions[agent] = shortest_step(env, agent, goal)
            _, rewards, terms, truncs, infos = step_all(env, actions)
            total += sum(rewards.values())
            passes_with_countdown += sum(env.last_reward_terms["countdown"])
            assert not any(truncs.values())
    assert all(terms.values()) and infos["agent_0"]["metrics"]["success"] == 1.0
    assert infos["agent_0"]["metrics"]["doors_passed"] == 8.0  # every agent through both doors, once
    assert passes_with_countdown == 2  # agents 1 and 2 beat their own countdowns
    assert infos["agent_0"]["metrics"]["episode_length"] < 250


# -- shaped rewards --------------------------------------------------------------------------
def test_reward_terms_hand_computed():
    terms = timed_reward_terms(
        distance=[10, 0, 5, 20],
        max_distance=20,
        in_goal=[False, True, False, False],
        step=150,
        checkpoints=[(150, 0.3), (300, 0.1)],
        pressing=[0, -1, -1, 1],
        first_pass=[-1, -1, 0, 0],
        countdown_pass=[False, False, False, True],
    )
    assert terms["time"] == pytest.approx([-0.5, 0.0, -0.25, -1.0])
    assert terms["checkpoint"] == [-1.0, 0.0, 0.0, -1.0]  # 0.5 and 1.0 are beyond 0.3
    assert terms["in_goal"] == [0.25] * 4
    assert terms["guard"] == [2.0, 0.0, 0.0, 0.0]  # agent 0 holds plate 0 while agents 2 and 3 pass door 0
    assert terms["countdown"] == [0.0, 0.0, 0.0, 1.0]
    assert terms["success"] == [0.0] * 4
    weights = TimedRewardWeights(time=1.0, checkpoint=2.0, in_goal=0.0, guard=0.5, countdown=3.0, success=9.0)
    assert weighted_sum(terms, weights.as_dict()) == pytest.approx([-1.5, 0.0, -0.25, 0.0])


def test_guard_and_countdown_rewards_in_play():
    weights = {"time": 0.0, "in_goal": 0.0, "checkpoint": 0.0}
    env = make(layout=SMALL_MAP, plate_access=SMALL_ACCESS, reward_weights=weights, max_cycles=None)
    env.reset(seed=0)
    assert env.world.xy() == [(2, 4), (3, 4)]
    env.world.set_state([(0, 4), (2, 3)])  # agent 0 on the plate, agent 1 below the door
    step_all(env, [NOOP, UP])  # agent 1 into the doorway: not a pass yet
    _, rewards, *_ = step_all(env, [NOOP, UP])  # agent 1 passes while agent 0 guards
    assert rewards == {"agent_0": 1.0, "agent_1": 0.0}
    step_all(env, [NOOP, DOWN])
    _, rewards, *_ = step_all(env, [NOOP, UP])  # back and forth: only the first pass counts
    assert rewards == {"agent_0": 0.0, "agent_1": 0.0}
    step_all(env, [RIGHT, UP])  # agent 0 steps off: 3 steps of countdown; agent 1 makes way
    step_all(env, [UP, NOOP])  # (1, 3)
    step_all(env, [RIGHT, NOOP])  # (2, 3)
    _, rewards, *_ = step_all(env, [UP, NOOP])  # into the doorway on the 3rd step after stepping off
    assert env.world.xy()[0] == (2, 2)
    _, rewards, *_ = step_all(env, [UP, NOOP])  # out of it, the door closed behind: still a countdown pass
    assert rewards == {"agent_0": 1.0, "agent_1": 0.0}
    assert not env.world.door_open[0]


def test_checkpoint_penalty_fires_once_at_its_step():
    weights = {"time": 0.0, "in_goal": 0.0, "success": 0.0}
    env = make(layout=SMALL_MAP, plate_access=SMALL_ACCESS, reward_weights=weights, checkpoints=[(2, 0.5)])
    env.reset(seed=0)
    env.world.set_state([(2, 4), (2, 1)])  # distances 4 and 1, of at most 6
    per_step = [list(step_all(env, [NOOP, NOOP])[1].values()) for _ in range(3)]
    assert per_step == [[0.0, 0.0], [-1.0, 0.0], [0.0, 0.0]]


def test_weights_and_configuration():
    with pytest.raises(ValueError, match="Unknown reward weight"):
        make(reward_weights={"speed": 1.0})
    with pytest.raises(ValueError, match="plate 5"):
        make(plate_access=((5, 3), (0, 3)))
    env = make(plate_access=((0, 3), (1, 4), (None, 0), (1, 9)), reward_weights=TimedRewardWeights(time=0.0))
    obs, _ = env.reset(seed=0)
    assert [o[-1] for o in obs.values()] == [3, 4, 0, 9]
    env.world.set_state([(0, 27), (1, 27), (2, 27), (3, 27)])
    _, rewards, *_ = step_all(env, [NOOP] * 4)
    assert all(r == 0.0 for r in rewards.values())  # only the time term was non-zero so far


def test_seeded_starts_and_render():
    env = pressureplate_timed_v0.parallel_env(render_mode="rgb_array")
    env.reset(seed=5)
    starts = env.world.xy()
    env.reset(seed=5)
    assert env.world.xy() == starts and sorted(starts) == sorted(env.layout.starts)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.shape == (28 * 24, 14 * 24, 3)
