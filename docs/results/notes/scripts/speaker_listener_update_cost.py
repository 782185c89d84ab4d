"""What a vector step with its update costs, for several speaker-listener configurations, in alternating rounds.

Each configuration is a model as ``speaker_listener_sweep.py`` builds it (the fast preset with the
JSON overrides over it, on ``--n-envs`` batched worlds, normalised observations with
``--norm-obs``). After ``--warmup`` vector steps past ``learning_starts``, each of ``--rounds``
rounds trains every model for ``--steps`` vector steps, one model after another, and times it. The
figures are per vector step: the median and range over the rounds, and each configuration's ratio
to the first one's in the same round (median and range), so that the machine's drift cancels out.

    python docs/results/notes/scripts/speaker_listener_update_cost.py --threads 2 --n-envs 64 --norm-obs \\
        twins='{"policy_kwargs": {"n_critics": 2}}' one_critic='{"policy_kwargs": {"n_critics": 1}}'

MADDPG's YAML entry for the id (``maddpg.yml``: batches of 1024, one update per vector step, delay
2, a discount of 0.8, 2 x 128 actors and 2 x 256 critics, simplex actions, the team critic, one
critic) is the base of every configuration; ``--base`` replaces it.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import torch as th
import yaml
from speaker_listener_sweep import ENV_ID, build_model, merge_settings  # the sibling script: its folder is on sys.path

from sb3_maddpg.zoo.registration import hyperparams_file, yaml_namespace

#: The entry's keys that are not the algorithm's constructor arguments (rl-zoo3 reads them itself).
ZOO_ONLY_KEYS = ("policy", "n_timesteps", "n_envs", "normalize", "monitor_kwargs")


def entry_settings() -> dict:
    """MADDPG's YAML entry for the id, as constructor arguments."""
    entry = yaml.safe_load(hyperparams_file("maddpg").read_text())[ENV_ID]
    entry["policy_kwargs"] = eval(entry["policy_kwargs"], {"nn": th.nn, **yaml_namespace()})
    return {key: value for key, value in entry.items() if key not in ZOO_ONLY_KEYS}


def spread(values: list[float], digits: int = 2) -> str:
    return f"{statistics.median(values):.{digits}f} ({min(values):.{digits}f}-{max(values):.{digits}f})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("configs", nargs="+", help="NAME=JSON overrides over the base; the first is the reference")
    parser.add_argument("--base", type=json.loads, help="JSON settings under every configuration (default: the entry)")
    parser.add_argument("--n-envs", type=int, default=64)
    parser.add_argument("--norm-obs", action="store_true")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--steps", type=int, default=100, help="vector steps per model and round")
    parser.add_argument("--warmup", type=int, default=40, help="vector steps with updates before the first round")
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    configs = dict(config.split("=", 1) for config in args.configs)
    base = entry_settings() if args.base is None else args.base
    models = {}
    for name, overrides in configs.items():
        model = build_model(merge_settings(base, json.loads(overrides)), args.n_envs, seed=0, norm_obs=args.norm_obs)
        model.learn(model.learning_starts + args.n_envs * args.warmup)
        models[name] = model
    times: dict[str, list[float]] = {name: [] for name in models}
    for _ in range(args.rounds):
        for name, model in models.items():
            start = time.perf_counter()
            model.learn(args.n_envs * args.steps, reset_num_timesteps=False)
            times[name].append((time.perf_counter() - start) / args.steps * 1000)
    reference = times[next(iter(times))]
    print(f"{args.n_envs} worlds, {args.threads} thread(s), {args.rounds} rounds of {args.steps} vector steps")
    for name, values in times.items():
        ratios = [value / first for value, first in zip(values, reference, strict=True)]
        print(f"{name}: {spread(values, 1)} ms a vector step with its update; x{spread(ratios)} of the first")


if __name__ == "__main__":
    main()
