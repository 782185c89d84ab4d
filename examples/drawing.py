"""Collaborative drawing: MADDPG agents trace and fill an MNIST digit's contour.

Nataraj and Pai's setup: 20 agents of radius 0.02, 25-step episodes, about 10,000 episodes. The
script trains one model per task, evaluates it beside random agents on the same 100
episodes, and writes a picture of each (the last frame of one episode, trained beside
random), a GIF per task, and ``results.json`` with the metrics and CPU seconds.

The default schedule is the fast preset of the other examples (an update every 4 steps,
batch 256, lr 1e-3). ``--paper`` uses the MADDPG paper's (an update every 100 steps, batch
1024, lr 1e-2): with 20 agents sharing one summed reward it did worse than random in our
runs, and so did one update per episode at lr 1e-3 (see docs/results.rst).

    python examples/drawing.py --episodes 1000           # 20 agents, both tasks, Nataraj and Pai's reward
    python examples/drawing.py --episodes 1000 --credit difference --share-parameters  # what learns at 20
    python examples/drawing.py --episodes 500 --agents 5 # a quick look

With 20 agents every agent's reward carries the other 19 agents' distances (Nataraj and Pai's
summed shared term). ``--credit difference`` gives each agent its difference reward instead,
its own ``-|D_i|`` (tracing) or ``D_i`` (filling): the same team objective, since the shared
term is a sum over agents. ``--share-parameters`` trains one actor and one critic for all the
(identical) agents.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import time

import gymnasium as gym
import numpy as np
import torch as th

import sb3_maddpg  # noqa: F401
from sb3_maddpg import MADDPG
from sb3_maddpg.common.evaluation import RandomPolicy, evaluate_agents
from sb3_maddpg.envs.rendering import save_gif
from sb3_maddpg.zoo.presets import FAST_HYPERPARAMS, PAPER_HYPERPARAMS

TASKS = {"trace": "sb3_maddpg/ImageTracing-v0", "fill": "sb3_maddpg/ImageFilling-v0"}


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--paper", action="store_true", help="the paper's update schedule and learning rate")
    parser.add_argument("--agents", type=int, default=20)
    parser.add_argument("--tasks", nargs="+", default=list(TASKS), choices=list(TASKS))
    parser.add_argument(
        "--credit",
        default="team",
        choices=["team", "difference"],
        help="the env's credit option: Nataraj and Pai's shared term for everyone, or each agent's difference reward",
    )
    parser.add_argument("--share-parameters", action="store_true", help="one actor and one critic for all agents")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-episodes", type=int, default=100)
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("results/drawing"))
    return parser.parse_args()


def episode_frames(policy, env: gym.Env, seed: int) -> list[np.ndarray]:
    obs, _ = env.reset(seed=seed)
    frames, done = [env.render()], False
    while not done:
        obs, _, terminated, truncated, _ = env.step(policy.predict(obs, deterministic=True)[0])
        frames.append(env.render())
        done = terminated or truncated
    return frames


def main() -> None:
    args = parse_args()
    th.set_num_threads(1)
    args.out.mkdir(parents=True, exist_ok=True)
    results = {}
    for task in args.tasks:
        env_kwargs = dict(n_agents=args.agents, credit=args.credit)

        def make_env(env_id: str = TASKS[task], env_kwargs: dict = env_kwargs) -> gym.Env:
            return gym.make(env_id, **env_kwargs)

        timesteps = args.episodes * 25
        warm_up = min(1024 * 25, timesteps // 10)
        # The warm-up is a tenth of training, at most the paper's 1024 episodes.
        schedule = {**(PAPER_HYPERPARAMS if args.paper else FAST_HYPERPARAMS), "learning_starts": warm_up}
        policy_kwargs = dict(share_parameters=args.share_parameters)
        model = MADDPG("MlpPolicy", make_env(), seed=args.seed, policy_kwargs=policy_kwargs, **schedule)
        start = time.process_time()
        model.learn(timesteps)
        cpu = time.process_time() - start
        model.save(args.out / f"maddpg_{task}.zip")
        random = RandomPolicy(make_env().action_space, seed=args.seed)
        trained_eval = evaluate_agents(model, make_env(), args.eval_episodes, seed=10_000).summary()
        random_eval = evaluate_agents(random, make_env(), args.eval_episodes, seed=10_000).summary()
        results[task] = {
            "maddpg": trained_eval,
            "random": random_eval,
            "cpu_seconds": cpu,
            "episodes": args.episodes,
            "agents": args.agents,
            "hyperparameters": schedule,
            "env_kwargs": env_kwargs,
            "policy_kwargs": policy_kwargs,
        }
        print(f"{task}: {args.episodes} episodes, {args.agents} agents, {cpu / 60:.1f} CPU min")
        for key in trained_eval:
            print(f"  {key:<20} MADDPG {trained_eval[key]:>9.3f}   random {random_eval[key]:>9.3f}")
        render_env = gym.make(TASKS[task], render_mode="rgb_array", **env_kwargs)
        trained_frames = episode_frames(model, render_env, args.seed)
        random_frames = episode_frames(random, render_env, args.seed)
        save_gif(
            [np.hstack(pair) for pair in zip(trained_frames, random_frames, strict=True)],
            args.out / f"{task}.gif",
            fps=6,
        )
        import imageio.v3 as iio

        iio.imwrite(args.out / f"{task}_final.png", np.hstack([trained_frames[-1], random_frames[-1]]))
    (args.out / "results.json").write_text(json.dumps(results, indent=2, default=str))
    print(f"Wrote {args.out}/results.json, <task>.gif and <task>_final.png (left: MADDPG, right: random)")


if __name__ == "__main__":
    main()
