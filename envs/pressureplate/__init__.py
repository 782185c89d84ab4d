"""PressurePlate: cooperative grid-world environments where agents hold doors open for each other.

- :mod:`.pressureplate_v0`: upstream's rules (uoe-agents/pressureplate, MIT, Trevor McInroe 2021;
  see ``LICENSE-pressureplate``), ported to the current PettingZoo API with its observation bugs fixed.
- :mod:`.pressureplate_timed_v0`: the timed-plate variant of the PressurePlate course report.

The grid core (:mod:`.core`), layouts (:mod:`.layouts`), observations (:mod:`.sensors`), rewards and
metrics (:mod:`.rewards`), map analysis (:mod:`.geometry`) and drawing (:mod:`.rendering`) are kept
apart from the two scenario modules.
"""
