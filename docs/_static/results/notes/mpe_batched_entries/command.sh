cd "$(git rev-parse --show-toplevel)"
python benchmarks/benchmark.py --jobs 2 --algos maddpg iddpg --seeds 100 --no-random \
  --envs sb3_maddpg/SimpleSpread-v0 sb3_maddpg/SimpleTag-v0 sb3_maddpg/SimpleAdversary-v0 sb3_maddpg/SimplePush-v0 sb3_maddpg/SimpleCrypto-v0 \
  -n 512000 --params n_envs:64 train_freq:1 gradient_steps:1 batch_size:1024 "learning_rate:'lin_1e-3_1e-4'" policy_delay:2 \
  "normalize:'dict(norm_obs=True, norm_reward=False)'" \
  "policy_kwargs:'dict(net_arch=dict(pi=[128, 128], qf=[256, 256]), activation_fn=nn.ReLU)'" \
  --out results/tuning-mpe-batched
