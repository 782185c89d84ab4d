"""How the legacy files here were made: with sb3-maddpg at commit 4233af8 (before plain forms),
which pickled every non-JSON entry of a model and the whole replay buffer.

Run from a checkout of that commit: ``python tests/data/make_legacy_files.py``. Kept tiny
(8-unit networks, a 50-transition buffer) so the files stay a few kilobytes each.
"""

import json
import pathlib

import gymnasium as gym
import numpy as np

import sb3_maddpg  # noqa: F401
from sb3_maddpg import IDDPG, MADDPG

HERE = pathlib.Path(__file__).parent
ENV = "sb3_maddpg/SimpleSpread-v0"
SETTINGS = dict(learning_starts=20, batch_size=8, buffer_size=50, seed=0, policy_kwargs=dict(net_arch=[8]))

if __name__ == "__main__":
    expected = {}
    obs, _ = gym.make(ENV).reset(seed=123)
    for algo in (MADDPG, IDDPG):
        model = algo("MlpPolicy", ENV, **SETTINGS).learn(40)
        name = f"legacy_{algo.__name__.lower()}"
        model.save(HERE / f"{name}.zip")
        expected[name] = {
            "num_timesteps": model.num_timesteps,
            "n_updates": model._n_updates,
            "action": model.predict(obs, deterministic=True)[0].tolist(),
        }
        if algo is MADDPG:
            model.save_replay_buffer(HERE / "legacy_replay_buffer.pkl")
            expected["legacy_replay_buffer"] = {"size": model.replay_buffer.size(), "pos": model.replay_buffer.pos}
    expected["observation"] = np.asarray(obs).tolist()
    (HERE / "legacy_expected.json").write_text(json.dumps(expected, indent=1))
