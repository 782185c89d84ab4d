"""Environment stepping speed of every family, in one run (random actions, joint steps/s).

    python benchmarks/env_speed.py [seconds_per_case]

Each family's module (``env_speed_<family>.py``, also runnable alone) times its own cases
and its reference (mpe2's simple_spread for the drawing envs); ratios are always between
figures of this one run. Targets: the batched MPE at 64 worlds >= 100x raw mpe2 at N=3 and
>= 200x at N=20 (``env_speed_mpe.py``: N = 3 and 20, 1, 64 and 1024 worlds, in alternating
rounds); drawing >= 20x mpe2 at 20 agents; PressurePlate and the rover domain >= 10,000 joint
steps/s at their defaults.
"""

from __future__ import annotations

import importlib
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).parent))

FAMILIES = ("env_speed_mpe", "env_speed_drawing", "env_speed_pressureplate", "env_speed_rover")


def main() -> None:
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 2.0
    for module_name in FAMILIES:
        module = importlib.import_module(module_name)
        print(f"== {module_name.removeprefix('env_speed_')}")
        for row in module.run(seconds):
            print("   " + ", ".join(f"{k}={v:.1f}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()))


if __name__ == "__main__":
    main()
