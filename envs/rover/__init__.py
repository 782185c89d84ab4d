"""The tightly coupled rover domain (seed 003): ``rover_domain_v0`` with its sensors and rewards.

``rover_domain_v0`` exposes ``env`` (AEC), ``raw_env`` and ``parallel_env``; the pure sensor and
reward functions are in :mod:`.sensors` and :mod:`.rewards`.
"""
