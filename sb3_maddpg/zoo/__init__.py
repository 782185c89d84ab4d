"""rl-zoo3 integration: the ``sb3-maddpg`` command, packaged YAML hyperparameters, Optuna samplers.

- :mod:`sb3_maddpg.zoo.cli`: ``sb3-maddpg train|enjoy|record_video|plot_train|plot_from_file|all_plots``
  (also ``python -m sb3_maddpg.zoo``);
- :mod:`sb3_maddpg.zoo.registration`: :func:`~sb3_maddpg.zoo.registration.register`, for calling
  rl-zoo3's functions from your own code;
- :mod:`sb3_maddpg.zoo.samplers`: the Optuna search space of MADDPG and IDDPG;
- :mod:`sb3_maddpg.zoo.presets`: the MADDPG paper's settings as Python dicts (no rl-zoo3 needed);
- :mod:`sb3_maddpg.zoo.patches`: rl-zoo3's experiment manager building batched envs (``n_envs > 1``) and
  passing this package's ``lin_<start>_<end>`` learning rates on.

Importing this package imports neither rl-zoo3 nor the algorithms.
"""
