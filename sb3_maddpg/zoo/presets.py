"""The MADDPG paper's training settings, importable without rl-zoo3.

The values of the authors' released code (Lowe et al., 2017; see docs/bibliography.rst):
Adam at 1e-2, gamma 0.95, tau 0.01, batches of 1024 transitions, one gradient step every 100
env steps after 1024 x 25 = 25,600 warm-up transitions, 2 x 64 ReLU networks, gradient-norm
clip 0.5, an L2 penalty of 1e-3 on the actors' pre-activation outputs, the soft Gumbel-softmax
at temperature 1 for discrete actions, and 25-step episodes (60,000 of them: 1.5 M env steps).

Example::

    import gymnasium as gym
    from sb3_maddpg import MADDPG
    from sb3_maddpg.zoo.presets import PAPER_ENV_KWARGS, PAPER_HYPERPARAMS, PAPER_TIMESTEPS

    env = gym.make("sb3_maddpg/SimpleSpeakerListener-v0", **PAPER_ENV_KWARGS)
    model = MADDPG("MlpPolicy", env, **PAPER_HYPERPARAMS).learn(PAPER_TIMESTEPS)

The ``paper`` entry of the packaged rl-zoo3 files ``hyperparams/maddpg.yml`` and
``hyperparams/iddpg.yml`` holds the same values (a test keeps them equal); ``sb3-maddpg train
--preset paper`` selects it.
"""

from __future__ import annotations

from typing import Any

from torch import nn

#: Keyword arguments of :class:`~sb3_maddpg.MADDPG` and :class:`~sb3_maddpg.IDDPG`.
PAPER_HYPERPARAMS: dict[str, Any] = {
    "learning_rate": 1e-2,
    "gamma": 0.95,
    "tau": 0.01,
    "batch_size": 1024,
    "learning_starts": 25_600,
    "train_freq": 100,
    "gradient_steps": 1,
    "max_grad_norm": 0.5,
    "actor_reg": 1e-3,
    "gumbel_estimator": "soft",
    "gumbel_temperature": 1.0,
    "policy_kwargs": {"net_arch": [64, 64], "activation_fn": nn.ReLU},
}

#: The fast preset of the examples, the learning tests and ``benchmarks/reproduce.py``: the
#: paper's discount and networks with an update every 4 env steps (batch 256, Adam at 1e-3).
FAST_HYPERPARAMS: dict[str, Any] = {
    "learning_rate": 1e-3,
    "batch_size": 256,
    "train_freq": 4,
    "learning_starts": 1000,
    "gamma": 0.95,
    "tau": 0.01,
}

#: TD3's remedies for the critics' overestimate (as in MATD3), added to a preset: twin critics per
#: agent with the smaller target, target policy smoothing, delayed actor and target updates. The
#: ``SimpleSpeakerListener-v0`` entry of ``hyperparams/maddpg.yml`` adds the twin critics and the
#: delay to the fast preset (with simplex actions, to which target smoothing does not apply).
TD3_OPTIONS: dict[str, Any] = {
    "policy_kwargs": {"n_critics": 2},
    "target_policy_noise": 0.2,
    "target_noise_clip": 0.5,
    "policy_delay": 2,
}

#: Keyword arguments of the environment: 25-step episodes.
PAPER_ENV_KWARGS: dict[str, Any] = {"max_cycles": 25}

#: The paper's training length: 60,000 episodes of 25 steps.
PAPER_TIMESTEPS = 1_500_000
