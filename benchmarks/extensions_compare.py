"""Small measured comparisons of the paper's extensions (the tables of ``docs/extensions.rst``).

Each run is short (a CPU minute or less), so these are smoke-scale comparisons, not the
paper's protocol:

- ``estimators``: the discrete estimators of Tilbury et al. (2023) on speaker-listener, or on
  PressurePlate ``linear-4p`` (``--task pressureplate``; ``--variants`` picks some);
- ``inferred``: inferred against true policies on speaker-listener (discrete, as the paper);
- ``ensembles``: K=3 ensembles against single policies on keep-away (SimplePush) or
  predator-prey (``--task predator_prey``, SimpleTag), each role of each model played against
  each role of the other (cross-play), with the normalised scores of the paper's Figure 5.

Every run prints one JSON line: its configuration, seed, the evaluation curve (task metric
every ``--eval-every`` steps on the same seeded episodes), the final evaluation and the CPU
seconds it took.

    python benchmarks/extensions_compare.py estimators --seeds 0 1 --steps 12000
    python benchmarks/extensions_compare.py ensembles --task predator_prey --seeds 0 1 --steps 100000

Normalised scores (Figure 5): for one seed, each role's mean return in each of the four
pairings, rescaled so that the role's worst pairing is 0 and its best is 1; a model's score in
a role is the mean over the two opponents it faced.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
import time
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th

import sb3_maddpg  # noqa: F401  (registers the env ids)
from sb3_maddpg import MADDPG
from sb3_maddpg.common.evaluation import evaluate_agents

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from reproduce import TeamSwap, normalised_scores

SPEAKER_LISTENER = "sb3_maddpg/SimpleSpeakerListener-v0"
PUSH = "sb3_maddpg/SimplePush-v0"
TAG = "sb3_maddpg/SimpleTag-v0"
PRESSUREPLATE = "sb3_maddpg/PressurePlate-linear-4p-v0"
#: env, env keywords, extra model keywords, curve metric of each task an estimator study runs on.
ESTIMATOR_TASKS: dict[str, tuple[str, dict, dict, str]] = {
    "speaker_listener": (SPEAKER_LISTENER, dict(continuous_actions=False), {}, "target_distance_mean"),
    "pressureplate": (PRESSUREPLATE, {}, dict(gamma=0.99), "furthest_room"),
}
#: env and curve metric (the good team's) of each task an ensemble study runs on.
ENSEMBLE_TASKS: dict[str, tuple[str, str]] = {
    "keep_away": (PUSH, "agent_goal_distance_mean"),
    "predator_prey": (TAG, "touches"),
}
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


def run_estimators(seeds: list[int], steps: int, every: int, task: str, variants: list[str] | None) -> None:
    env_id, env_kwargs, task_kwargs, metric = ESTIMATOR_TASKS[task]
    for name in variants or ESTIMATORS:
        for seed in seeds:
            model, env, curve, cpu = train_with_curve(
                env_id, env_kwargs, {**task_kwargs, **ESTIMATORS[name]}, seed, steps, every, metric
            )
            print(json.dumps(dict(study="estimators", task=task, variant=name, seed=seed, curve=curve, cpu_s=cpu,
                                  final=final_summary(model, env))), flush=True)  # fmt: skip


def run_inferred(seeds: list[int], steps: int, every: int, task: str, variants: list[str] | None) -> None:
    for name, kwargs in {"true policies": {}, "inferred policies": dict(infer_policies=True)}.items():
        for seed in seeds:
            model, env, curve, cpu = train_with_curve(
                SPEAKER_LISTENER, dict(continuous_actions=False), kwargs, seed, steps, every, "target_distance_mean"
            )
            kl = model.logger.name_to_value.get("train/inference_kl")
            print(json.dumps(dict(study="inferred", variant=name, seed=seed, curve=curve, cpu_s=cpu, inference_kl=kl,
                                  final=final_summary(model, env))), flush=True)  # fmt: skip


def run_ensembles(seeds: list[int], steps: int, every: int, task: str, variants: list[str] | None) -> None:
    env_id, metric = ENSEMBLE_TASKS[task]
    for seed in seeds:
        models = {}
        for name, kwargs in {"single": {}, "ensemble K=3": dict(n_sub_policies=3)}.items():
            model, env, curve, cpu = train_with_curve(env_id, {}, kwargs, seed, steps, every, metric)
            models[name] = model
            print(json.dumps(dict(study="ensembles", task=task, variant=name, seed=seed, curve=curve, cpu_s=cpu)),
                  flush=True)  # fmt: skip
        env = gym.make(env_id)
        in_team = np.array([team == "adversary" for team in env.unwrapped.agent_spec.teams])
        rows = []
        for adversary_name, adversary_model in models.items():
            for agent_name, agent_model in models.items():
                # episode_start is passed, so an ensemble draws its sub-policies afresh every episode.
                result = evaluate_agents(TeamSwap(adversary_model, agent_model, in_team), env, 100, seed=20_000)
                returns = result.agent_returns.mean(axis=0)
                rows.append(dict(adversary=adversary_name, agent=agent_name,
                                 adversary_return=float(returns[in_team].mean()),
                                 agent_return=float(returns[~in_team].mean()),
                                 **{metric: result.mean(metric)}))  # fmt: skip
        for row in rows:
            print(json.dumps(dict(study="ensembles-crossplay", task=task, seed=seed, **row)), flush=True)
        scores = {role: normalised_scores(rows, role, f"{role}_return") for role in ("adversary", "agent")}
        print(json.dumps(dict(study="ensembles-normalised", task=task, seed=seed, scores=scores)), flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("study", choices=["estimators", "inferred", "ensembles"])
    parser.add_argument(
        "--task",
        default=None,
        help="estimators: speaker_listener | pressureplate; ensembles: keep_away | predator_prey",
    )
    parser.add_argument(
        "--variants", nargs="+", default=None, help=f"estimators to run (default all: {list(ESTIMATORS)})"
    )
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--steps", type=int, default=12_000)
    parser.add_argument("--eval-every", type=int, default=3_000)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    np.set_printoptions(precision=3)
    default_task = {"estimators": "speaker_listener", "inferred": "speaker_listener", "ensembles": "keep_away"}
    {"estimators": run_estimators, "inferred": run_inferred, "ensembles": run_ensembles}[args.study](
        args.seeds, args.steps, args.eval_every, args.task or default_task[args.study], args.variants
    )


if __name__ == "__main__":
    main()
