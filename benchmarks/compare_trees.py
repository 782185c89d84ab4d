"""Same speed before and after: training throughput and update time of two source trees, in alternating rounds.

The companion of ``param_hashes.py``: a behaviour-preserving change proves its bits there and its speed
here. Each round runs every workload once on each tree, each tree in a subprocess of its own that imports
``sb3_maddpg`` from that tree alone (``param_hashes._import_tree``); the order of the two trees alternates
from round to round (ABBA), so a drift of the machine's speed reaches both alike. Printed: the median of
each tree's per-round figures and the median and range of the per-round ratios new / base (above 1:
the new tree is faster).

Workloads (one torch thread, SimpleSpread with N=3 unless named):

- ``dense_16``: MADDPG training env steps/s on 16 batched worlds, an update every vector step, batch 256;
- ``entry_speaker_listener``: the speaker-listener YAML entry's shape (64 batched worlds, a team critic,
  simplex actions, 2 x 256 critics, batch 1024, delayed actors), env steps/s;
- ``update_1024``: ms per gradient step (targets, critics, actors, Polyak) from a filled buffer, batch 1024;
- ``update_td3``: the same with twin critics, target smoothing and delayed actors (MATD3's options).

    python benchmarks/compare_trees.py --base-rev 3dece36                 # this checkout against a commit
    python benchmarks/compare_trees.py --base /tmp/base --new . --rounds 9
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import statistics
import subprocess
import sys
import time
from typing import Any

from param_hashes import _import_tree, add_tree_arguments, trees

SPREAD = "sb3_maddpg/SimpleSpread-v0"
SPEAKER_LISTENER = "sb3_maddpg/SimpleSpeakerListener-v0"
#: name -> (env id, n_envs, algorithm kwargs, timed steps, or None for the update workloads)
WORKLOADS: dict[str, tuple[str, int, dict[str, Any], int | None]] = {
    "dense_16": (SPREAD, 16, dict(train_freq=1, batch_size=256), 3200),
    "entry_speaker_listener": (
        SPEAKER_LISTENER,
        64,
        dict(
            train_freq=1,
            batch_size=1024,
            gamma=0.8,
            policy_delay=2,
            policy_kwargs=dict(net_arch=dict(pi=[128, 128], qf=[256, 256]), simplex_actions=True, team_critic=True),
        ),
        6400,
    ),
    "update_1024": (SPREAD, 1, dict(batch_size=1024), None),
    "update_td3": (
        SPREAD,
        1,
        dict(batch_size=1024, policy_kwargs=dict(n_critics=2), target_policy_noise=0.2, policy_delay=2),
        None,
    ),
}
UPDATES = 200  # gradient steps timed per update workload and round


def _measure(name: str) -> float:
    """One workload's figure: env steps/s, or ms per gradient step."""
    import sb3_maddpg

    env_id, n_envs, kwargs, steps = WORKLOADS[name]
    env = sb3_maddpg.make_vec_env(env_id, n_envs=n_envs, seed=0)
    model = sb3_maddpg.MADDPG("MlpPolicy", env, learning_starts=1024, buffer_size=100_000, seed=0, **kwargs)
    model.learn(2048)  # fills past learning_starts and warms every path up
    if steps is not None:
        start = time.perf_counter()
        model.learn(steps, reset_num_timesteps=False)
        return steps / (time.perf_counter() - start)
    start = time.perf_counter()
    model.train(gradient_steps=UPDATES, batch_size=model.batch_size)
    return 1000 * (time.perf_counter() - start) / UPDATES


def _worker(tree: pathlib.Path, names: list[str]) -> None:
    _import_tree(tree)
    import torch as th

    th.set_num_threads(1)
    import sb3_maddpg

    source = pathlib.Path(sb3_maddpg.__file__).resolve().parent.parent
    if source != tree:
        raise RuntimeError(f"sb3_maddpg imported from {source}, not from {tree}")
    print(json.dumps({name: _measure(name) for name in names}))


def _round(tree: pathlib.Path, names: list[str]) -> dict[str, float]:
    command = [sys.executable, __file__, "--worker", str(tree), "--workloads", *names]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    result = subprocess.run(command, capture_output=True, text=True, env=env, cwd=tree, check=False)
    if result.returncode != 0:
        raise RuntimeError(f"the round on {tree} failed:\n{result.stderr[-4000:]}")
    return json.loads(result.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_tree_arguments(parser)
    parser.add_argument("--workloads", nargs="+", default=list(WORKLOADS), choices=list(WORKLOADS))
    parser.add_argument("--rounds", type=int, default=5, help="alternating rounds (each runs both trees)")
    parser.add_argument("--tolerance", type=float, default=0.05, help="largest slowdown of a median ratio")
    args = parser.parse_args()
    if args.worker is not None:
        _worker(args.worker.resolve(), args.workloads)
        return
    if args.rounds < 1:
        parser.error(f"--rounds must be at least 1, not {args.rounds}")
    base, new = trees(args, parser)
    tree_of = {"base": base, "new": new}
    figures: dict[str, list[dict[str, float]]] = {"base": [], "new": []}
    for index in range(args.rounds):
        order = ("base", "new") if index % 2 == 0 else ("new", "base")
        for label in order:
            figures[label].append(_round(tree_of[label], args.workloads))
        print(f"round {index + 1}/{args.rounds} done", flush=True)
    print(f"\nbase {base}\nnew  {new}\n{args.rounds} rounds, alternating\n")
    print(f"{'workload':24s} {'unit':8s} {'base':>10s} {'new':>10s}  new/base speed: median [range]")
    slower = []
    for name in args.workloads:
        unit = "steps/s" if WORKLOADS[name][3] is not None else "ms/upd"
        base = [round_[name] for round_ in figures["base"]]
        new = [round_[name] for round_ in figures["new"]]
        # speed ratios: above 1 the new tree is faster, for rates and for times alike
        ratios = [n / b if unit == "steps/s" else b / n for b, n in zip(base, new, strict=True)]
        median = statistics.median(ratios)
        print(
            f"{name:24s} {unit:8s} {statistics.median(base):10.2f} {statistics.median(new):10.2f}  "
            f"{median:.3f} [{min(ratios):.3f}, {max(ratios):.3f}]"
        )
        if median < 1 - args.tolerance:
            slower.append(name)
    print(
        f"\nslower than base by more than {args.tolerance:.0%}: {slower}"
        if slower
        else f"\nevery median ratio at least {1 - args.tolerance:.2f}"
    )
    sys.exit(1 if slower else 0)


if __name__ == "__main__":
    main()
