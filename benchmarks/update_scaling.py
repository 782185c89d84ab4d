"""Time one full MADDPG update for N agents, batched beside a per-agent loop of the same networks.

A full update is what ``MADDPG.train`` does per gradient step: target actions and target Q,
the critics' loss and step, the actors' loss and step, and the Polyak updates. The batched
version is the package's own ``MADDPG.train``; the loop version runs N separate ``nn.Linear``
MLPs of the same sizes agent by agent (how most implementations are written). Both sample
their batch from the same replay buffer in every update. Achieved
GFLOP/s are counted from the layer sizes and compared with a dense matmul measured in the
same run (the machine's practical limit). The three take turns in each of ``--rounds`` rounds, and
the speed-up and the share of the matmul rate are medians of the per-round figures, so a change in
the machine's speed during the run (common on shared machines) cancels out.

    python benchmarks/update_scaling.py [--agents 3 6 12 24] [--batch 1024] [--threads 1] [--rounds 5]

Synthetic replay data with the shapes of SimpleSpread-N (obs 6N, 5 actions) keeps the
figures independent of the env.
"""

from __future__ import annotations

import argparse
import itertools
import time
from collections.abc import Callable

import numpy as np
import torch as th
from gymnasium import spaces
from torch import nn

from sb3_maddpg import MADDPG
from sb3_maddpg.envs.joint_env import AgentSpec

HIDDEN = (64, 64)
ACT_DIM = 5


def make_model(n_agents: int, batch: int) -> MADDPG:
    obs_dim = 6 * n_agents
    obs_space = spaces.Box(-np.inf, np.inf, (n_agents, obs_dim), np.float32)
    act_space = spaces.Box(0.0, 1.0, (n_agents, ACT_DIM), np.float32)
    spec = AgentSpec(
        tuple(f"agent_{i}" for i in range(n_agents)),
        (obs_dim,) * n_agents,
        (ACT_DIM,) * n_agents,
        False,
        ("agent",) * n_agents,
    )
    model = MADDPG(
        "MlpPolicy",
        None,
        batch_size=batch,
        buffer_size=4 * batch,
        seed=0,
        _init_setup_model=False,
        policy_kwargs=dict(net_arch=list(HIDDEN)),
    )
    model.observation_space, model.action_space, model.agent_spec, model.n_envs = obs_space, act_space, spec, 1
    model._setup_model()
    buffer = model.replay_buffer
    rng = np.random.default_rng(0)
    buffer.observations[:] = rng.normal(size=buffer.observations.shape)
    buffer.next_observations[:] = rng.normal(size=buffer.next_observations.shape)
    buffer.actions[:] = rng.uniform(-1, 1, size=buffer.actions.shape)
    buffer.agent_rewards[:] = rng.normal(size=buffer.agent_rewards.shape)
    buffer.full = True
    from stable_baselines3.common.logger import configure

    model.set_logger(configure(None, []))
    return model


def mlp(sizes: list[int]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(itertools.pairwise(sizes)):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class LoopMADDPG:
    """The same update written agent by agent with separate networks and optimizers.

    Each update samples its batch from ``replay_buffer`` (the batched model's), as the batched
    update does, so both sides pay the same sampling.
    """

    def __init__(self, n_agents: int, obs_dim: int, batch: int, replay_buffer) -> None:
        self.n, self.obs_dim, self.batch, self.replay_buffer = n_agents, obs_dim, batch, replay_buffer
        critic_in = n_agents * (obs_dim + ACT_DIM)
        self.actors = [mlp([obs_dim, *HIDDEN, ACT_DIM]) for _ in range(n_agents)]
        self.critics = [mlp([critic_in, *HIDDEN, 1]) for _ in range(n_agents)]
        self.actor_targets = [mlp([obs_dim, *HIDDEN, ACT_DIM]) for _ in range(n_agents)]
        self.critic_targets = [mlp([critic_in, *HIDDEN, 1]) for _ in range(n_agents)]
        self.actor_opts = [th.optim.Adam(a.parameters(), lr=1e-3, fused=True) for a in self.actors]
        self.critic_opts = [th.optim.Adam(c.parameters(), lr=1e-3, fused=True) for c in self.critics]

    def update(self) -> None:
        data = self.replay_buffer.sample(self.batch)
        obs, next_obs, rewards = data.observations, data.next_observations, data.agent_rewards
        actions = data.actions.view(-1, self.n, ACT_DIM)
        with th.no_grad():
            next_actions = th.stack([th.tanh(self.actor_targets[i](next_obs[:, i])) for i in range(self.n)], 1)
            next_input = th.cat([next_obs.flatten(1), next_actions.flatten(1)], 1)
        critic_input = th.cat([obs.flatten(1), actions.flatten(1)], 1)
        for i in range(self.n):
            with th.no_grad():
                target = rewards[:, i : i + 1] + 0.95 * self.critic_targets[i](next_input)
            loss = (self.critics[i](critic_input) - target).pow(2).mean()
            self.critic_opts[i].zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(self.critics[i].parameters(), 0.5)
            self.critic_opts[i].step()
        for i in range(self.n):
            pre = self.actors[i](obs[:, i])
            joint = actions.clone()
            joint[:, i] = th.tanh(pre)
            loss = -self.critics[i](th.cat([obs.flatten(1), joint.flatten(1)], 1)).mean() + 1e-3 * pre.pow(2).mean()
            self.actor_opts[i].zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(self.actors[i].parameters(), 0.5)
            self.actor_opts[i].step()
        with th.no_grad():
            for online, target in zip(
                self.actors + self.critics, self.actor_targets + self.critic_targets, strict=True
            ):
                for p, tp in zip(online.parameters(), target.parameters(), strict=True):
                    tp.lerp_(p, 0.01)


def update_flops(n_agents: int, batch: int) -> float:
    """Floating-point operations the batched update performs, from the layer sizes (2 per multiply-add).

    Forward: actor target and actor; critic target, critic and the actor loss's critic pass. Backward:
    every actor and critic weight gradient, and the input gradients of every layer after the first. The
    first layer needs none (its input is observations and buffer actions), except the own action's
    rows in the actor loss's pass. The loop also computes the critic's weight gradients and its whole
    first-layer input gradient in the actor loss's backward pass, which the batched update skips.
    """
    obs_dim = 6 * n_agents

    def macs(sizes: list[int]) -> tuple[int, int]:
        layers = [a * b for a, b in itertools.pairwise(sizes)]
        return sum(layers), sum(layers[1:])

    actor, actor_later = macs([obs_dim, *HIDDEN, ACT_DIM])
    critic, critic_later = macs([n_agents * (obs_dim + ACT_DIM), *HIDDEN, 1])
    own_action_rows = ACT_DIM * HIDDEN[0]
    per_agent = (3 * actor + actor_later) + (4 * critic + 2 * critic_later + own_action_rows)
    return 2.0 * n_agents * batch * per_agent


def interleaved_seconds(calls: dict[str, Callable[[], object]], rounds: int, min_time: float) -> dict[str, list[float]]:
    """Seconds per call of each function, one figure per round, the functions taking turns within
    each round: a change in the machine's speed during the run then reaches every function alike."""
    for call in calls.values():
        call()  # warm-up
    seconds: dict[str, list[float]] = {name: [] for name in calls}
    for _ in range(rounds):
        for name, call in calls.items():
            start, count = time.perf_counter(), 0
            while count < 2 or time.perf_counter() - start < min_time:
                call()
                count += 1
            seconds[name].append((time.perf_counter() - start) / count)
    return seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--agents", type=int, nargs="+", default=[3, 6, 12, 24])
    parser.add_argument("--batch", type=int, default=1024)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--rounds", type=int, default=5, help="alternating timing rounds per N (medians are printed)")
    parser.add_argument("--round-time", type=float, default=0.5, help="seconds each contender runs per round")
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    a, b = th.randn(1024, 1024), th.randn(1024, 1024)
    print(f"torch {th.__version__}, {args.threads} thread(s), batch {args.batch}, hidden {HIDDEN}")
    print(f"medians of {args.rounds} rounds, in each the batched update, the loop and a 1024x1024 matmul in turn\n")
    header = f"{'N':>3} {'batched ms':>11} {'loop ms':>9} {'speed-up':>9} {'(range)':>13} {'GFLOP/s':>8} {'matmul':>7}"
    print(f"{header} {'% of matmul':>12}")
    for n in args.agents:
        model = make_model(n, args.batch)
        loop = LoopMADDPG(n, 6 * n, args.batch, model.replay_buffer)
        seconds = interleaved_seconds(
            {"batched": lambda model=model: model.train(1, args.batch), "loop": loop.update, "matmul": lambda: a @ b},
            args.rounds,
            args.round_time,
        )
        batched, looped, matmul = (np.array(seconds[name]) for name in ("batched", "loop", "matmul"))
        speed_ups = looped / batched
        gflops = update_flops(n, args.batch) / batched / 1e9
        peak = 2 * 1024**3 / matmul / 1e9
        spread = f"{speed_ups.min():.2f}-{speed_ups.max():.2f}"
        print(
            f"{n:>3} {np.median(batched) * 1e3:>11.2f} {np.median(looped) * 1e3:>9.2f} {np.median(speed_ups):>8.2f}x "
            f"{spread:>13} {np.median(gflops):>8.1f} {np.median(peak):>7.1f} {np.median(gflops / peak):>11.0%}"
        )


if __name__ == "__main__":
    main()
