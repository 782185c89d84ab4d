# rl-zoo3 hyperparameters of MATD3 (sb3_maddpg.MATD3), found by `sb3-maddpg train --algo matd3`.
#
# MATD3 (Ackermann et al., 2019) is MADDPG with twin critics (n_critics=2 in policy_kwargs), target
# policy smoothing (target_policy_noise 0.2, target_noise_clip 0.5; tanh actions only) and delayed
# actor and target updates (policy_delay 2): its class defaults, so they are not repeated below.
# Every entry mirrors maddpg.yml's, so the two algorithms compare at the same settings and budget;
# the comments there say where each setting comes from, and how exploration (`exploration_noise`,
# or rl-zoo3's `noise_type` / `noise_std`) and `monitor_kwargs` work.
#
# Keys are MATD3's keyword arguments plus rl-zoo3's own (n_timesteps, n_envs, env_kwargs, ...).
# The budgets (n_timesteps) are starting points, not tuned results.

# The MADDPG paper (Lowe et al., 2017): Adam 1e-2, gamma 0.95, tau 0.01, batch 1024, one
# update every 100 steps after 25,600 random steps, 2x64 ReLU, grad clip 0.5, actor output
# L2 1e-3, soft Gumbel-softmax at temperature 1, 25-step episodes, 60,000 episodes.
paper:
  n_timesteps: !!float 1.5e6
  policy: MlpPolicy
  learning_rate: !!float 1e-2
  gamma: 0.95
  tau: 0.01
  batch_size: 1024
  learning_starts: 25600
  train_freq: 100
  gradient_steps: 1
  max_grad_norm: 0.5
  actor_reg: !!float 1e-3
  gumbel_estimator: soft
  gumbel_temperature: 1.0
  policy_kwargs: "dict(net_arch=[64, 64], activation_fn=nn.ReLU)"
  env_kwargs:
    max_cycles: 25

# Many worlds, few updates (select with `sb3-maddpg train --preset batched ...`): 32 batched
# worlds (the MPE ids step them in one batch: docs/envs/mpe.rst), one update per vector step (32
# env steps an update, against 4 in the entries below), Adam's step falling linearly from 1e-3 to
# 1e-4, 480,000 steps (15,000 updates). It goes over the id's own entry. On speaker-listener
# (docs/results/notes/speaker_listener.rst, "Time to the headline"), over the single-env entry that
# MADDPG had for the id then (2 x 128, a critic per agent: 77 % in about 32 CPU minutes), four
# seeds trained in 8 minutes each on one core, touching the target at the end of 45.5 % of
# held-out episodes; MADDPG's entry for the id is now batched itself (64 worlds, a team critic).
batched:
  n_timesteps: !!float 4.8e5
  n_envs: 32
  train_freq: 1
  gradient_steps: 1
  learning_rate: lin_1e-3_1e-4

# MPE scenarios of the paper. The anchor `mpe` holds the single-env settings (more frequent, smaller
# updates than the paper's: examples/speaker_listener.py), which the drawing entries use; each MPE entry
# puts its batched settings over them, with the budget that trains in about 6 minutes on one core.
sb3_maddpg/SimplePush-v0:
  <<: &mpe
    n_timesteps: !!float 1e6
    policy: MlpPolicy
    learning_rate: !!float 1e-3
    gamma: 0.95
    tau: 0.01
    batch_size: 256
    buffer_size: 1000000
    learning_starts: 1000
    train_freq: 4
    gradient_steps: 1
    exploration_noise: 0.1
    max_grad_norm: 0.5
    actor_reg: !!float 1e-3
    policy_kwargs: "dict(net_arch=[64, 64], activation_fn=nn.ReLU)"
  # Batched (docs/results/notes/mpe.rst, "Batched entries"): the speaker-listener entry's recipe without
  # its task-specific parts (team critic, relaxed moves, discount 0.8): 64 worlds, one update per vector step,
  # batches of 1024, Adam's step falling from 1e-3 to 1e-4, observations normalised, 2 x 256 critics and
  # 2 x 128 actors (MATD3 delays its actors by default); checked on tuning seed 100 only.
  n_timesteps: !!float 5.12e5
  normalize: "dict(norm_obs=True, norm_reward=False)"
  n_envs: 64
  train_freq: 1
  gradient_steps: 1
  learning_rate: lin_1e-3_1e-4
  batch_size: 1024
  policy_kwargs: "dict(net_arch=dict(pi=[128, 128], qf=[256, 256]), activation_fn=nn.ReLU)"
  # The scalar reward (Monitor, EvalCallback's best model) follows the good agent's (minus its distance to
  # the goal; the adversary's task is the opposite), not the mean of the two.
  env_kwargs:
    reward_team: agent

# Cooperative communication: MADDPG's entry (its comment in maddpg.yml) with MATD3's twin critics
# (MADDPG's entry has one critic): 64 batched worlds, one update per vector step, the relaxed
# moves, one team critic, a discount of 0.8, observations normalised by VecNormalize, 2 x 256
# critics and 2 x 128 actors, batches of 1024, Adam's step falling from 1e-3 to 1e-4, 832,000
# steps (docs/results/notes/speaker_listener.rst, "Time to the headline").
sb3_maddpg/SimpleSpeakerListener-v0:
  <<: *mpe
  n_timesteps: !!float 8.32e5
  gamma: 0.8
  # Observations only (the rewards stay the env's); the statistics are saved with the model.
  normalize: "dict(norm_obs=True, norm_reward=False)"
  n_envs: 64
  train_freq: 1
  gradient_steps: 1
  learning_rate: lin_1e-3_1e-4
  batch_size: 1024
  policy_kwargs: "dict(net_arch=dict(pi=[128, 128], qf=[256, 256]), activation_fn=nn.ReLU, simplex_actions=True, team_critic=True)"
  # info["is_success"] at episode end (the paper's success): in the monitor files for `plot_train -y success`.
  monitor_kwargs: "dict(info_keywords=('is_success',))"

# The paper's navigation and predator-prey runs used 128 units.
sb3_maddpg/SimpleSpread-v0:
  <<: *mpe
  # Batched (docs/results/notes/mpe.rst, "Batched entries"): the speaker-listener entry's recipe without
  # its task-specific parts (team critic, relaxed moves, discount 0.8): 64 worlds, one update per vector step,
  # batches of 1024, Adam's step falling from 1e-3 to 1e-4, observations normalised, 2 x 256 critics and
  # 2 x 128 actors (MATD3 delays its actors by default); checked on tuning seed 100 only.
  n_timesteps: !!float 5.12e5
  normalize: "dict(norm_obs=True, norm_reward=False)"
  n_envs: 64
  train_freq: 1
  gradient_steps: 1
  learning_rate: lin_1e-3_1e-4
  batch_size: 1024
  policy_kwargs: "dict(net_arch=dict(pi=[128, 128], qf=[256, 256]), activation_fn=nn.ReLU)"

sb3_maddpg/SimpleAdversary-v0:
  <<: *mpe
  # Batched (docs/results/notes/mpe.rst, "Batched entries"): the speaker-listener entry's recipe without
  # its task-specific parts (team critic, relaxed moves, discount 0.8): 64 worlds, one update per vector step,
  # batches of 1024, Adam's step falling from 1e-3 to 1e-4, observations normalised, 2 x 256 critics and
  # 2 x 128 actors (MATD3 delays its actors by default); checked on tuning seed 100 only.
  n_timesteps: !!float 5.12e5
  normalize: "dict(norm_obs=True, norm_reward=False)"
  n_envs: 64
  train_freq: 1
  gradient_steps: 1
  learning_rate: lin_1e-3_1e-4
  batch_size: 1024
  policy_kwargs: "dict(net_arch=dict(pi=[128, 128], qf=[256, 256]), activation_fn=nn.ReLU)"
  # info["is_success"] at episode end (the paper's success): in the monitor files for `plot_train -y success`.
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  # The scalar reward (Monitor, EvalCallback's best model) follows the good agents', the team whose success
  # is the env's (good_success), not the mean with the adversary's opposite reward.
  env_kwargs:
    reward_team: agent

sb3_maddpg/SimpleTag-v0:
  <<: *mpe
  # Batched (docs/results/notes/mpe.rst, "Batched entries"): the speaker-listener entry's recipe without
  # its task-specific parts (team critic, relaxed moves, discount 0.8): 64 worlds, one update per vector step,
  # batches of 1024, Adam's step falling from 1e-3 to 1e-4, observations normalised, 2 x 256 critics and
  # 2 x 128 actors (MATD3 delays its actors by default); checked on tuning seed 100 only.
  n_timesteps: !!float 3.84e5
  normalize: "dict(norm_obs=True, norm_reward=False)"
  n_envs: 64
  train_freq: 1
  gradient_steps: 1
  learning_rate: lin_1e-3_1e-4
  batch_size: 1024
  policy_kwargs: "dict(net_arch=dict(pi=[128, 128], qf=[256, 256]), activation_fn=nn.ReLU)"
  # The scalar reward (Monitor, EvalCallback's best model) follows the predators' (+10 per touch, the
  # paper's predator-prey score), not the mean with the prey's opposite reward.
  env_kwargs:
    reward_team: adversary

sb3_maddpg/SimpleCrypto-v0:
  <<: *mpe
  # Batched (docs/results/notes/mpe.rst, "Batched entries"): the speaker-listener entry's recipe without
  # its task-specific parts (team critic, relaxed moves, discount 0.8): 64 worlds, one update per vector step,
  # batches of 1024, Adam's step falling from 1e-3 to 1e-4, observations normalised, 2 x 256 critics and
  # 2 x 128 actors (MATD3 delays its actors by default); checked on tuning seed 100 only.
  n_timesteps: !!float 5.12e5
  normalize: "dict(norm_obs=True, norm_reward=False)"
  n_envs: 64
  train_freq: 1
  gradient_steps: 1
  learning_rate: lin_1e-3_1e-4
  batch_size: 1024
  policy_kwargs: "dict(net_arch=dict(pi=[128, 128], qf=[256, 256]), activation_fn=nn.ReLU)"
  # info["is_success"] at episode end (the paper's success): in the monitor files for `plot_train -y success`.
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  # The scalar reward (Monitor, EvalCallback's best model) follows Bob's (Alice shares it), the team whose
  # success is the env's (bob_correct), not the mean with Eve's opposite reward.
  env_kwargs:
    reward_team: bob

# Collaborative drawing with Nataraj and Pai's 20 agents, the settings of `examples/drawing.py --credit
# difference` (docs/results.rst: 1,000 episodes beat random agents on every task metric). Each agent
# is credited with its difference reward, its own -|D_i| (tracing) or D_i (filling), which sums to
# Nataraj and Pai's shared term; with the shared term itself 1,000 episodes did not beat random agents.
# MADDPG's critics see the env's global state (critic_input "auto").
sb3_maddpg/ImageTracing-v0: &drawing
  <<: *mpe
  n_timesteps: !!float 2.5e4
  learning_starts: 2500
  env_kwargs:
    n_agents: 20
    credit: difference

sb3_maddpg/ImageFilling-v0:
  <<: *drawing

# PressurePlate: discrete actions (Gumbel-softmax exploration), 500-step episodes, so a
# longer horizon; straight-through estimator near the temperatures Tilbury et al. (2023) found best.
sb3_maddpg/PressurePlate-linear-4p-v0: &pressureplate
  n_timesteps: !!float 2e6
  policy: MlpPolicy
  learning_rate: !!float 5e-4
  gamma: 0.99
  tau: 0.01
  batch_size: 256
  buffer_size: 1000000
  learning_starts: 10000
  train_freq: 4
  gradient_steps: 1
  gumbel_estimator: straight_through
  gumbel_temperature: 0.7
  max_grad_norm: 0.5
  actor_reg: !!float 1e-3
  policy_kwargs: "dict(net_arch=[128, 128], activation_fn=nn.ReLU)"
  # info["is_success"] at episode end (the paper's success): in the monitor files for `plot_train -y success`.
  monitor_kwargs: "dict(info_keywords=('is_success',))"

sb3_maddpg/PressurePlate-linear-5p-v0:
  <<: *pressureplate
  n_timesteps: !!float 3e6

sb3_maddpg/PressurePlate-linear-6p-v0:
  <<: *pressureplate
  n_timesteps: !!float 4e6

# The PressurePlate report anneals the Gumbel-softmax temperature.
sb3_maddpg/PressurePlateTimed-v0:
  <<: *pressureplate
  gumbel_temperature: lin_1.0_0.5

# Rover domain, the rover paper's learners: 2x512 tanh actors, critics with 512-wide tanh state and
# action branches, lr 1e-4, tau 1e-3, gamma 0.99, batch 512, noise 0.5 (the paper's noise is
# Ornstein-Uhlenbeck: rl-zoo3 reserves `noise_type`, so it is Gaussian here), 50-step episodes.
sb3_maddpg/RoverDomain-v0:
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  learning_rate: !!float 1e-4
  gamma: 0.99
  tau: 0.001
  batch_size: 512
  buffer_size: 1000000
  learning_starts: 5000
  train_freq: 1
  gradient_steps: 1
  exploration_noise: 0.5
  max_grad_norm: 0.5
  actor_reg: 0.0
  policy_kwargs: "dict(net_arch=dict(pi=[512, 512], qf=[]), activation_fn=nn.Tanh, critic_branch_size=512)"
