"""The main job: MADDPG on cooperative communication, beside IDDPG and a random policy.

Trains MADDPG and IDDPG with the same budget and seed on ``SimpleSpeakerListener-v0``
(the MADDPG paper's decisive task: the listener only reaches the target if it uses the
speaker's message), evaluates both and a random policy on the same 100 episodes, prints the
paper's metrics, and writes a learning-curve PNG and a GIF of one MADDPG episode.

    python examples/speaker_listener.py                    # a few CPU minutes
    python examples/speaker_listener.py --timesteps 300000 # a longer budget
"""

from __future__ import annotations

import argparse
import json
import pathlib
import time

import gymnasium as gym
import matplotlib
import torch as th

import sb3_maddpg  # noqa: F401  (registers the env ids)
from sb3_maddpg import IDDPG, MADDPG
from sb3_maddpg.common.callbacks import MetricsEvalCallback
from sb3_maddpg.common.evaluation import RandomPolicy, evaluate_agents
from sb3_maddpg.envs.rendering import save_gif
from sb3_maddpg.zoo.presets import FAST_HYPERPARAMS

matplotlib.use("Agg")
import matplotlib.pyplot as plt

ENV_ID = "sb3_maddpg/SimpleSpeakerListener-v0"


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--timesteps", type=int, default=30_000, help="env steps per algorithm (25 per episode)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--discrete", action="store_true", help="discrete actions (Gumbel-softmax) instead of Box")
    parser.add_argument("--eval-episodes", type=int, default=100)
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("results/speaker_listener"))
    parser.add_argument("--threads", type=int, default=1, help="torch threads (1 is fastest for these small nets)")
    return parser.parse_args()


def train(algo: type[MADDPG], args: argparse.Namespace) -> tuple[MADDPG, list[dict], float]:
    def make_env() -> gym.Env:
        return gym.make(ENV_ID, continuous_actions=not args.discrete)

    curve = MetricsEvalCallback(make_env, eval_freq=max(args.timesteps // 10, 1), n_episodes=20)
    model = algo("MlpPolicy", make_env(), seed=args.seed, **FAST_HYPERPARAMS)
    start = time.process_time()
    model.learn(args.timesteps, callback=curve, progress_bar=True)
    return model, curve.history, time.process_time() - start


def plot(curves: dict[str, list[dict]], random: dict[str, float], path: pathlib.Path) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for name, history in curves.items():
        steps = [h["timesteps"] for h in history]
        axes[0].plot(steps, [h["target_nearest"] for h in history], marker="o", label=name)
        axes[1].plot(steps, [h["target_distance"] for h in history], marker="o", label=name)
    axes[0].axhline(random["target_nearest"], color="grey", ls="--", label="random")
    axes[1].axhline(random["target_distance"], color="grey", ls="--", label="random")
    axes[0].set(xlabel="env steps", ylabel="target is the nearest landmark (last step)", ylim=(-0.02, 1.02))
    axes[1].set(xlabel="env steps", ylabel="distance to target (last step)")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend()
    fig.suptitle("Cooperative communication (SimpleSpeakerListener-v0), 20 evaluation episodes per point")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def record_episode(model: MADDPG, args: argparse.Namespace, path: pathlib.Path) -> None:
    env = gym.make(ENV_ID, continuous_actions=not args.discrete, render_mode="rgb_array")
    obs, _ = env.reset(seed=args.seed)
    frames, done = [env.render()], False
    while not done:
        action, _ = model.predict(obs, deterministic=True)
        obs, _, terminated, truncated, _ = env.step(action)
        frames.append(env.render())
        done = terminated or truncated
    save_gif([frame[::2, ::2] for frame in frames], path, fps=8)
    env.close()


def main() -> None:
    args = parse_args()
    th.set_num_threads(args.threads)
    args.out.mkdir(parents=True, exist_ok=True)
    eval_env = gym.make(ENV_ID, continuous_actions=not args.discrete)
    results, curves, cpu_seconds = {}, {}, {}
    for algo in (MADDPG, IDDPG):
        print(f"Training {algo.__name__} for {args.timesteps} steps ...", flush=True)
        model, curves[algo.__name__], cpu_seconds[algo.__name__] = train(algo, args)
        results[algo.__name__] = evaluate_agents(model, eval_env, args.eval_episodes, seed=10_000).summary()
        model.save(args.out / f"{algo.__name__.lower()}.zip")
        if algo is MADDPG:
            maddpg = model
    random = RandomPolicy(eval_env.action_space, seed=args.seed)
    results["random"] = evaluate_agents(random, eval_env, args.eval_episodes, seed=10_000).summary()

    print(f"\n{ENV_ID}, {args.eval_episodes} evaluation episodes (25 steps), deterministic policies")
    columns = f"{'target reach':>13} {'touches it':>11} {'avg distance':>13} {'mean return':>12} {'CPU s':>7}"
    print(f"{'policy':<8} {columns}")
    for name, summary in results.items():
        cpu = f"{cpu_seconds[name]:.0f}" if name in cpu_seconds else "-"
        print(
            f"{name:<8} {summary['target_reached']:>13.1%} {summary['target_touched']:>11.1%} "
            f"{summary['target_distance']:>13.3f} "
            f"{summary['return']:>12.2f} {cpu:>7}"
        )
    plot(curves, results["random"], args.out / "learning_curve.png")
    record_episode(maddpg, args, args.out / "maddpg_episode.gif")
    (args.out / "results.json").write_text(json.dumps({"results": results, "curves": curves}, indent=2))
    print(f"\nWrote {args.out / 'learning_curve.png'}, {args.out / 'maddpg_episode.gif'} and results.json")


if __name__ == "__main__":
    main()
