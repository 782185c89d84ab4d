"""Why a speaker-listener listener stops short: probe a trained model's critics and listener.

For evaluation episodes of a model saved by ``reproduce.py`` (``maddpg_seed0.zip``...), at step 20
(when the listener has come to rest), this prints:

- both agents' Q-values for the listener's action and for forces of growing size towards the
  target. The reward is shared and never positive (``-d^2``), so both critics estimate the same
  non-positive value: a positive or much larger listener Q is the listener critic's overestimate;
- the listener's force with its velocity set to zero as it is moved onto the target along the
  line to it. A listener that converges on the target pulls towards it all the way; one that
  pushes away near it settles on a ring around the target;
- the same at the target itself (at rest there, reward 0 forever): both critics' values of the
  policy's force and of no force;
- the final metrics of ``reproduce.py``'s 100 evaluation episodes (the same start states),
  ``target_nearest`` among them: whether the listener went where the message said.

    python docs/results/notes/scripts/speaker_listener_probe.py results/reproduce/speaker_listener/maddpg_seed0.zip
"""

from __future__ import annotations

import argparse
import pathlib

import gymnasium as gym
import numpy as np
import torch as th

import sb3_maddpg  # noqa: F401
from sb3_maddpg import IDDPG, MADDPG
from sb3_maddpg.common.evaluation import evaluate_agents

ENV_ID = "sb3_maddpg/SimpleSpeakerListener-v0"
PROBE_STEP = 20


def listener_action(force: np.ndarray, simplex: bool = False) -> np.ndarray:
    """mpe2's continuous move ``(a2 - a1, a4 - a3)`` for a force in ``[-1, 1]^2``.

    :param simplex: as a probability vector (``simplex_actions``): the force's mass on the moves,
        the rest on the no-op; a force beyond ``|fx| + |fy| = 1`` is scaled back to that edge
    """
    if not simplex:
        return np.array([0.5, 0.5 - force[0] / 2, 0.5 + force[0] / 2, 0.5 - force[1] / 2, 0.5 + force[1] / 2])
    force = force / max(1.0, float(np.abs(force).sum()))
    moves = np.array([-force[0], force[0], -force[1], force[1]]).clip(min=0.0)
    return np.array([1.0 - moves.sum(), *moves])


def listener_force(action: np.ndarray) -> np.ndarray:
    return np.array([action[2] - action[1], action[4] - action[3]])


def q_values(model, obs: np.ndarray, action: np.ndarray) -> np.ndarray:
    """Each agent's (first) critic's value of the joint action, ``(N,)``."""
    policy = model.policy
    with th.no_grad():
        observations = th.as_tensor(obs[None], dtype=th.float32)
        context = policy.critic.context(policy.features(observations), None)
        scaled = th.as_tensor(policy.scale_action(action)[None], dtype=th.float32)
        return model.critic(context, policy.buffer_actions(scaled))[0, :, 0].numpy()


def probe(model, episode_seed: int) -> None:
    env = gym.make(ENV_ID)
    obs, _ = env.reset(seed=episode_seed)
    for _ in range(PROBE_STEP):
        action, _ = model.predict(obs, deterministic=True)
        obs, *_ = env.step(action)
    action, _ = model.predict(obs, deterministic=True)
    simplex = model.policy.simplex_actions
    goal = int(np.argmax(obs[0][:3]))  # the speaker sees the target's colour, brightest in its own channel
    landmarks = obs[1][2:8].reshape(3, 2)
    to_target = landmarks[goal]
    distance = float(np.linalg.norm(to_target))
    velocity = np.round(obs[1][:2], 3)
    print(f"episode {episode_seed}: listener at rest {distance:.3f} from the target, velocity {velocity}")
    q = q_values(model, obs, action)
    force = np.round(listener_force(action[1]), 2)
    print(f"  policy's action (force {force}): Q speaker {q[0]:+.3f}, listener {q[1]:+.3f}")
    for size in (0.5, 1.0):
        pushed = action.copy()
        pushed[1] = listener_action(size * to_target / distance, simplex)
        q = q_values(model, obs, pushed)
        print(f"  force {size:.1f} towards the target:{'':10} Q speaker {q[0]:+.3f}, listener {q[1]:+.3f}")
    for moved in (0.5, 0.9, 1.0):
        shifted = obs.copy()
        shifted[1][:2] = 0.0
        shifted[1][2:8] = (landmarks - moved * to_target).reshape(-1)
        force = listener_force(model.predict(shifted, deterministic=True)[0][1])
        along = float(force @ to_target / distance)
        print(f"  moved {moved:.0%} of the way, at rest: force {np.round(force, 2)}, {along:+.2f} towards the target")
    at_target = shifted  # moved 100 %: on the target, at rest
    action, _ = model.predict(at_target, deterministic=True)
    still = action.copy()
    still[1] = listener_action(np.zeros(2), simplex)
    q_policy, q_still = q_values(model, at_target, action), q_values(model, at_target, still)
    print(
        f"  on the target at rest: Q of the policy's force (speaker {q_policy[0]:+.3f}, listener {q_policy[1]:+.3f}), "
        f"of no force (speaker {q_still[0]:+.3f}, listener {q_still[1]:+.3f})"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("model", help="a MADDPG or IDDPG zip trained on SimpleSpeakerListener-v0")
    parser.add_argument("--episodes", type=int, default=3)
    args = parser.parse_args()
    algo = IDDPG if "iddpg" in pathlib.Path(args.model).name.lower() else MADDPG
    model = algo.load(args.model)
    for episode in range(args.episodes):
        probe(model, episode)
    summary = evaluate_agents(model, gym.make(ENV_ID), 100, seed=10_000).summary()
    print("100 evaluation episodes:", ", ".join(f"{key} {value:.3f}" for key, value in summary.items()))


if __name__ == "__main__":
    main()
