"""The rover paper's experiment: learners on the full 40-value observation and on autoencoder latents.

    python benchmarks/rover_autoencoder.py                       # the defaults below, about an hour of CPU
    python benchmarks/rover_autoencoder.py --latents 10 --timesteps 20000 --algos IDDPG   # a quick look

In one run:

1. random play on ``RoverDomain-v0`` (the paper's defaults) collects observations, which are
   de-duplicated and split 80/20;
2. one autoencoder per latent size (5, 10, 20) is trained with the paper's recipe
   (:func:`~sb3_maddpg.autoencoder.train_autoencoder`), and its train and test L1 losses are kept;
3. IDDPG (the paper's learner) and MADDPG train on the full observation and on each frozen
   latent (``policy_kwargs=dict(observation_encoder=LatentEncoder...)``); MADDPG's critics see all
   agents' (encoded) observations, so both learners differ only in the critic's reach;
4. every policy, and random rovers, is evaluated over 100 episodes without exploration noise.

Written under ``--out``: ``autoencoders.csv`` (the loss table), ``final.csv`` (one row per
learner, input and seed, with the CPU seconds), ``curves.csv`` and ``pois_observed.png`` (the
learning curves of POIs observed per episode), and the autoencoders as ``ae<latent>.pt``.

The paper trains with 2x512 tanh networks and one update per step. On two CPU cores that
costs tens of CPU minutes per run, so the default here is the package's fast preset (64x64
networks, an update every 4 steps, batch 256) for ``--timesteps`` steps; ``--paper-networks``
restores the paper's networks and hyperparameters.
"""

from __future__ import annotations

import argparse
import pathlib
import time
from typing import Any

import gymnasium as gym
import matplotlib
import numpy as np
import torch as th
from reproduce import write_csv  # the sibling script: benchmarks/ is on sys.path when run
from torch import nn

import sb3_maddpg  # noqa: F401
from sb3_maddpg import IDDPG, MADDPG
from sb3_maddpg.autoencoder import LatentEncoder, collect_observations, train_autoencoder
from sb3_maddpg.common.callbacks import MetricsEvalCallback
from sb3_maddpg.common.evaluation import RandomPolicy, evaluate_agents
from sb3_maddpg.envs.rover.rover_domain_v0 import parallel_env
from sb3_maddpg.zoo.presets import FAST_HYPERPARAMS

matplotlib.use("Agg")
import matplotlib.pyplot as plt

ENV_ID = "sb3_maddpg/RoverDomain-v0"
ALGOS = {"IDDPG": IDDPG, "MADDPG": MADDPG}
FAST = dict(FAST_HYPERPARAMS, gamma=0.99, exploration_noise=0.3)
#: The rover paper's learner (issue #5): lr 1e-4, tau 1e-3, batch 512, noise 0.5, 2x512 tanh actor, branched critic.
PAPER = dict(
    learning_rate=1e-4,
    tau=1e-3,
    gamma=0.99,
    batch_size=512,
    train_freq=1,
    learning_starts=5000,
    exploration_noise=0.5,
    noise_type="ornstein-uhlenbeck",
)
PAPER_POLICY = dict(net_arch=dict(pi=[512, 512], qf=[]), activation_fn=nn.Tanh, critic_branch_size=512)
METRICS = ["pois_observed", "global_reward", "return"]


def train_autoencoders(args: argparse.Namespace) -> list[dict[str, Any]]:
    start = time.process_time()
    observations = collect_observations(parallel_env(), n_episodes=args.ae_episodes, seed=0)
    collect_cpu = time.process_time() - start
    rows = []
    for latent in args.latents:
        start = time.process_time()
        result = train_autoencoder(observations, latent_dim=latent, epochs=args.ae_epochs, seed=0)
        cpu = time.process_time() - start
        result.save(args.out / f"ae{latent}.pt")
        rows.append(
            {
                "latent_dim": latent,
                "train_l1": round(result.train_loss[-1], 5),
                "test_l1": round(result.test_loss[-1], 5),
                "n_train": result.n_train,
                "n_test": result.n_test,
                "epochs": args.ae_epochs,
                "cpu_seconds": round(cpu, 1),
            }
        )
        print(
            f"autoencoder latent {latent}: train L1 {rows[-1]['train_l1']}, test L1 {rows[-1]['test_l1']} "
            f"({len(observations)} observations collected in {collect_cpu:.0f} CPU s, trained in {cpu:.0f})",
            flush=True,
        )
    return rows


def learner_kwargs(algo: str, inputs: str, args: argparse.Namespace) -> dict[str, Any]:
    hyperparams = dict(PAPER if args.paper_networks else FAST)
    policy_kwargs: dict[str, Any] = dict(PAPER_POLICY) if args.paper_networks else {}
    if algo == "MADDPG":
        policy_kwargs["critic_input"] = "observations"
    if inputs != "full":
        policy_kwargs["observation_encoder"] = LatentEncoder.from_file(args.out / f"ae{inputs}.pt", frozen=True)
    return dict(hyperparams, policy_kwargs=policy_kwargs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--latents", type=int, nargs="+", default=[5, 10, 20])
    parser.add_argument("--algos", nargs="+", default=list(ALGOS), choices=list(ALGOS))
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--timesteps", type=int, default=50_000, help="env steps per learner (1,000 episodes)")
    parser.add_argument("--ae-episodes", type=int, default=200, help="random episodes to collect observations from")
    parser.add_argument("--ae-epochs", type=int, default=20, help="autoencoder epochs (the paper: 200)")
    parser.add_argument("--eval-every", type=int, default=5_000)
    parser.add_argument("--paper-networks", action="store_true", help="the paper's 2x512 networks and settings")
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("results/rover"))
    args = parser.parse_args()
    th.set_num_threads(1)
    args.out.mkdir(parents=True, exist_ok=True)
    write_csv(args.out / "autoencoders.csv", train_autoencoders(args))

    def make_env() -> gym.Env:
        return gym.make(ENV_ID)

    random = evaluate_agents(RandomPolicy(make_env().action_space, 0), make_env(), 100, seed=10_000).summary()
    finals: list[dict[str, Any]] = [{"algo": "random", "inputs": "-", "seed": 0, "cpu_seconds": 0.0, **random}]
    curves: list[dict[str, Any]] = []
    for algo_name in args.algos:
        for inputs in ["full", *map(str, args.latents)]:
            for seed in args.seeds:
                callback = MetricsEvalCallback(make_env, eval_freq=args.eval_every, n_episodes=10)
                model = ALGOS[algo_name]("MlpPolicy", make_env(), seed=seed, **learner_kwargs(algo_name, inputs, args))
                start = time.process_time()
                model.learn(args.timesteps, callback=callback)
                cpu = time.process_time() - start
                final = evaluate_agents(model, make_env(), 100, seed=10_000).summary()
                row = {"algo": algo_name, "inputs": inputs, "seed": seed, "cpu_seconds": round(cpu, 1), **final}
                finals.append(row)
                curves += [{"algo": algo_name, "inputs": inputs, "seed": seed, **p} for p in callback.history]
                print(
                    f"{algo_name} {inputs}: "
                    + ", ".join(f"{m}={final[m]:.3f}" for m in METRICS)
                    + f" ({cpu:.0f} CPU s)",
                    flush=True,
                )
                write_csv(args.out / "final.csv", finals)
                write_csv(args.out / "curves.csv", curves)
    print("random: " + ", ".join(f"{m}={random[m]:.3f}" for m in METRICS))
    plot(curves, random, args.out / "pois_observed.png")
    print(f"Wrote {args.out}/autoencoders.csv, final.csv, curves.csv, pois_observed.png")


def plot(curves: list[dict[str, Any]], random: dict[str, float], path: pathlib.Path) -> None:
    algos = list(dict.fromkeys(r["algo"] for r in curves))
    fig, axes = plt.subplots(1, len(algos), figsize=(6 * len(algos), 4), sharey=True, squeeze=False)
    for ax, algo in zip(axes[0], algos, strict=True):
        for inputs in dict.fromkeys(r["inputs"] for r in curves if r["algo"] == algo):
            rows = [r for r in curves if r["algo"] == algo and r["inputs"] == inputs]
            steps = sorted({r["timesteps"] for r in rows})
            values = np.array([[r["pois_observed"] for r in rows if r["timesteps"] == s] for s in steps], dtype=float)
            label = "full observation" if inputs == "full" else f"latent {inputs}"
            ax.plot(steps, values.mean(1), label=label)
            ax.fill_between(steps, values.min(1), values.max(1), alpha=0.2)
        ax.axhline(random["pois_observed"], color="grey", ls="--", label="random")
        ax.set(xlabel="env steps", ylabel="POIs observed per episode", title=f"{algo} on {ENV_ID}")
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


if __name__ == "__main__":
    main()
