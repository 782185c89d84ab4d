"""Small measured comparisons of the paper's extensions (the tables of ``docs/extensions.rst``).

Each run is short (a CPU minute or less), so these are smoke-scale comparisons, not the
paper's protocol:

- ``estimators``: the discrete estimators of Tilbury et al. (2023) on speaker-listener;
- ``inferred``: inferred against true policies on speaker-listener (discrete, as the paper);
- ``ensembles``: K=3 ensembles against single policies on keep-away (SimplePush), each role
  of each model played against each role of the other (cross-play).

Every run prints one JSON line: its configuration, seed, the evaluation curve (task metric
every ``--eval-every`` steps on the same seeded episodes), the final evaluation and the CPU
seconds it took.

    python benchmarks/extensions_compare.py estimators --seeds 0 1 --steps 12000
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th

import sb3_maddpg  # noqa: F401  (registers the env ids)
from sb3_maddpg import MADDPG
from sb3_maddpg.common.evaluation import evaluate_agents

SPEAKER_LISTENER = "sb3_maddpg/SimpleSpeakerListener-v0"
PUSH = "sb3_maddpg/SimplePush-v0"
COMMON = dict(train_freq=4, batch_size=256, learning_starts=1000, buffer_size=100_000)

ESTIMATORS: dict[str, dict[str, Any]] = {
    "GS (soft, tau 1)": dict(gumbel_estimator="soft", gumbel_temperature=1.0),
    "STGS-1": dict(gumbel_estimator="straight_through", gumbel_temperature=1.0),
    "STGS-0.6": dict(gumbel_estimator="straight_through", gumbel_temperature=0.6),
    "TAGS (1 -> 0.5)": dict(gumbel_estimator="straight_through", gumbel_temperature="exp_1.0_0.5_0.8"),
    "GRMC-10 (tau 1)": dict(gumbel_estimator="gumbel_rao", gumbel_estimator_kwargs=dict(n_samples=10)),
    "GST (gap 1, tau 1)": dict(gumbel_estimator="gapped_straight_through"),
}


def train_with_curve(env_id: str, env_kwargs: dict, model_kwargs: dict, seed: int, steps: int, every: int, metric: str):
    env = gym.make(env_id, **env_kwargs)  # for evaluation: the model trains on its own copy
    model = MADDPG("MlpPolicy", gym.make(env_id, **env_kwargs), seed=seed, **COMMON, **model_kwargs)
    curve, start = [], time.process_time()
    for done in range(every, steps + 1, every):
        model.learn(every, reset_num_timesteps=done == every)
        curve.append((done, evaluate_agents(model, env, 20, seed=10_000).mean(metric)))
    cpu = time.process_time() - start
    return model, env, curve, cpu


def final_summary(model: Any, env: gym.Env) -> dict[str, float]:
    return evaluate_agents(model, env, 100, seed=20_000).summary()


def run_estimators(seeds: list[int], steps: int, every: int) -> None:
    for name, kwargs in ESTIMATORS.items():
        for seed in seeds:
            model, env, curve, cpu = train_with_curve(
                SPEAKER_LISTENER, dict(continuous_actions=False), kwargs, seed, steps, every, "target_distance_mean"
            )
            print(json.dumps(dict(study="estimators", variant=name, seed=seed, curve=curve, cpu_s=cpu,
                                  final=final_summary(model, env))), flush=True)  # fmt: skip


def run_inferred(seeds: list[int], steps: int, every: int) -> None:
    for name, kwargs in {"true policies": {}, "inferred policies": dict(infer_policies=True)}.items():
        for seed in seeds:
            model, env, curve, cpu = train_with_curve(
                SPEAKER_LISTENER, dict(continuous_actions=False), kwargs, seed, steps, every, "target_distance_mean"
            )
            kl = model.logger.name_to_value.get("train/inference_kl")
            print(json.dumps(dict(study="inferred", variant=name, seed=seed, curve=curve, cpu_s=cpu, inference_kl=kl,
                                  final=final_summary(model, env))), flush=True)  # fmt: skip


def evaluate_crossplay(env: gym.Env, adversary: MADDPG, agent: MADDPG, adversary_index: int, episodes: int):
    """The adversary of one model against the good agent of another, on the same seeded episodes.

    ``episode_start`` is passed, so an ensemble draws its sub-policies afresh every episode.
    """
    returns, agent_distance = np.zeros(env.unwrapped.agent_spec.n_agents), []
    for episode in range(episodes):
        obs, _ = env.reset(seed=20_000 + episode)
        done, start = False, np.array([True])
        while not done:
            action = agent.predict(obs, episode_start=start, deterministic=True)[0].copy()
            action[adversary_index] = adversary.predict(obs, episode_start=start, deterministic=True)[0][
                adversary_index
            ]
            obs, _, terminated, truncated, info = env.step(action)
            returns += info["agent_rewards"]
            done, start = terminated or truncated, np.array([False])
        agent_distance.append(info["metrics"]["agent_goal_distance_mean"])
    return returns / episodes, float(np.mean(agent_distance))


def run_ensembles(seeds: list[int], steps: int, every: int) -> None:
    for seed in seeds:
        models = {}
        for name, kwargs in {"single": {}, "ensemble K=3": dict(n_sub_policies=3)}.items():
            model, env, curve, cpu = train_with_curve(PUSH, {}, kwargs, seed, steps, every, "agent_goal_distance_mean")
            models[name] = model
            print(json.dumps(dict(study="ensembles", variant=name, seed=seed, curve=curve, cpu_s=cpu)), flush=True)
        env = gym.make(PUSH)
        adversary = env.unwrapped.agent_spec.names.index("adversary_0")
        for adversary_name, adversary_model in models.items():
            for agent_name, agent_model in models.items():
                returns, distance = evaluate_crossplay(env, adversary_model, agent_model, adversary, 100)
                print(json.dumps(dict(study="ensembles-crossplay", seed=seed, adversary=adversary_name,
                                      agent=agent_name, adversary_return=float(returns[adversary]),
                                      agent_return=float(returns[1 - adversary]),
                                      agent_goal_distance_mean=distance)), flush=True)  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("study", choices=["estimators", "inferred", "ensembles"])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--steps", type=int, default=12_000)
    parser.add_argument("--eval-every", type=int, default=3_000)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    np.set_printoptions(precision=3)
    {"estimators": run_estimators, "inferred": run_inferred, "ensembles": run_ensembles}[args.study](
        args.seeds, args.steps, args.eval_every
    )


if __name__ == "__main__":
    main()
