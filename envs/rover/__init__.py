"""The tightly coupled rover domain (Agogino and Tumer 2008): ``rover_domain_v0`` with its sensors and rewards.

``rover_domain_v0`` exposes ``env`` (AEC), ``raw_env``, ``parallel_env`` and ``batched_env``
(``n_envs`` worlds stepped in the same numpy calls, :mod:`.batch`). The pure sensor and reward
functions are in :mod:`.sensors` and :mod:`.rewards`; motion and the running episode scores,
shared by the single and the batched form, in :mod:`.world`.
"""
