"""Same bits before and after: parameter hashes after ``learn()`` on two source trees.

A behaviour-preserving change proves itself by training the same models, from the same seeds, with
the code before and after it, and finding every trained parameter bit for bit equal. The hashes
differ from one kind of CPU to another (MKL picks other kernels), so they are never stored: both
trees run here, now, each in its own subprocess that imports ``sb3_maddpg`` (and the environments,
``sb3_maddpg.envs``, which live in ``envs/``) from that tree alone.

The cases are those of the earlier before/after checks (tanh, discrete, simplex, ensemble, IDDPG with
two envs, the TD3 options, speaker-listener tanh and discrete), plus the policy's other layouts
(inferred policies, shared parameters, the branched critic, a local IDDPG critic with discrete actions),
and two on the package's batched worlds (``sb3_maddpg.make_vec_env``: speaker-listener, and the rover
with a critic that reads the global state).
A case's digest is the SHA-256 of the sorted per-tensor digests of the policy's state dict, so a
renamed state-dict key alone does not count as a difference; renamed keys are reported separately.

    python benchmarks/param_hashes.py --base-rev 4233af8          # a commit against this checkout
    python benchmarks/param_hashes.py --base /tmp/base --new .    # two checkouts
    python benchmarks/param_hashes.py --base-rev HEAD --cases tanh discrete

Exit status 0 when every case matches, 1 otherwise.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import pathlib
import subprocess
import sys
import tarfile
import tempfile
import time
from typing import Any

REPO = pathlib.Path(__file__).resolve().parent.parent
SPREAD = "sb3_maddpg/SimpleSpread-v0"
SPEAKER_LISTENER = "sb3_maddpg/SimpleSpeakerListener-v0"
FAST = dict(learning_starts=100, batch_size=64, buffer_size=5000, seed=0)

#: name -> (algorithm, env id, env kwargs, n_envs, algorithm kwargs)
CASES: dict[str, tuple[str, str, dict[str, Any], int, dict[str, Any]]] = {
    "tanh": ("MADDPG", SPREAD, {}, 1, {}),
    "discrete": ("MADDPG", SPREAD, {"continuous_actions": False}, 1, {}),
    "simplex": ("MADDPG", SPREAD, {}, 1, {"policy_kwargs": {"simplex_actions": True}}),
    "ensemble": ("MADDPG", SPREAD, {}, 1, {"n_sub_policies": 3}),
    "iddpg_2_envs": ("IDDPG", SPREAD, {}, 2, {}),
    "td3_options": (
        "MADDPG",
        SPREAD,
        {},
        1,
        {"policy_kwargs": {"n_critics": 2}, "target_policy_noise": 0.2, "policy_delay": 2},
    ),
    "speaker_listener_tanh": ("MADDPG", SPEAKER_LISTENER, {}, 1, {}),
    "speaker_listener_discrete": ("MADDPG", SPEAKER_LISTENER, {"continuous_actions": False}, 1, {}),
    "inferred_tanh": ("MADDPG", SPREAD, {}, 1, {"infer_policies": True}),
    "inferred_discrete": ("MADDPG", SPEAKER_LISTENER, {"continuous_actions": False}, 1, {"infer_policies": True}),
    "shared": ("MADDPG", SPREAD, {}, 1, {"policy_kwargs": {"share_parameters": True, "n_critics": 2}}),
    "branched_critic": ("MADDPG", SPREAD, {}, 1, {"policy_kwargs": {"critic_branch_size": 32}}),
    "iddpg_discrete": ("IDDPG", SPEAKER_LISTENER, {"continuous_actions": False}, 1, {}),
    # The package's batched worlds (BatchedVecEnv), where the cases above use SB3's DummyVecEnv.
    "batched_speaker_listener": ("MADDPG", SPEAKER_LISTENER, {}, 4, {"policy_kwargs": {"simplex_actions": True}}),
    "batched_rover_state_critic": ("MADDPG", "sb3_maddpg/RoverDomain-v0", {}, 4, {}),
}
#: The cases trained on ``sb3_maddpg.make_vec_env``'s batched worlds.
BATCHED_CASES = ("batched_speaker_listener", "batched_rover_state_critic")


def _import_tree(tree: pathlib.Path) -> None:
    """Make ``sb3_maddpg`` and ``sb3_maddpg.envs`` import from ``tree``, ahead of any installed copy."""
    import importlib.abc
    import importlib.util

    roots = {"sb3_maddpg": tree / "sb3_maddpg", "sb3_maddpg.envs": tree / "envs"}

    class TreeFinder(importlib.abc.MetaPathFinder):
        def find_spec(self, fullname, path=None, target=None):
            root = roots.get(fullname)
            if root is None:
                return None
            return importlib.util.spec_from_file_location(
                fullname, root / "__init__.py", submodule_search_locations=[str(root)]
            )

    sys.meta_path.insert(0, TreeFinder())


def _digest(tensor: Any) -> str:
    array = tensor.detach().cpu().contiguous().numpy()
    header = f"{array.dtype}{array.shape}".encode()
    return hashlib.sha256(header + array.tobytes()).hexdigest()


def _run_case(name: str, timesteps: int) -> dict[str, Any]:
    import gymnasium as gym
    from stable_baselines3.common.env_util import make_vec_env

    import sb3_maddpg

    algo, env_id, env_kwargs, n_envs, kwargs = CASES[name]
    if name in BATCHED_CASES:
        make_vec_env = sb3_maddpg.make_vec_env
    env = (
        make_vec_env(env_id, n_envs=n_envs, seed=0, env_kwargs=env_kwargs)
        if n_envs > 1
        else gym.make(env_id, **env_kwargs)
    )
    model = getattr(sb3_maddpg, algo)("MlpPolicy", env, **FAST, **kwargs).learn(timesteps)
    tensors = {key: _digest(value) for key, value in model.policy.state_dict().items()}
    return {"digest": hashlib.sha256("".join(sorted(tensors.values())).encode()).hexdigest(), "tensors": tensors}


def _worker(tree: pathlib.Path, cases: list[str], timesteps: int) -> None:
    _import_tree(tree)
    import torch as th

    th.set_num_threads(1)
    import sb3_maddpg

    source = pathlib.Path(sb3_maddpg.__file__).resolve().parent.parent
    if source != tree:
        raise RuntimeError(f"sb3_maddpg imported from {source}, not from {tree}")
    print(json.dumps({name: _run_case(name, timesteps) for name in cases}))


def _hashes(tree: pathlib.Path, cases: list[str], timesteps: int) -> dict[str, Any]:
    command = [sys.executable, __file__, "--worker", str(tree), "--cases", *cases, "--timesteps", str(timesteps)]
    env = {**os.environ, "PYTHONHASHSEED": "0", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    result = subprocess.run(command, capture_output=True, text=True, env=env, cwd=tree, check=False)
    if result.returncode != 0:
        raise RuntimeError(f"the run on {tree} failed:\n{result.stderr[-4000:]}")
    return json.loads(result.stdout.strip().splitlines()[-1])


def _export(rev: str) -> pathlib.Path:
    """``git archive rev`` unpacked into a fresh temporary folder."""
    target = pathlib.Path(tempfile.mkdtemp(prefix="param_hashes_"))
    archive = subprocess.run(["git", "-C", str(REPO), "archive", rev], capture_output=True, check=True).stdout
    with tempfile.TemporaryFile() as file:
        file.write(archive)
        file.seek(0)
        with tarfile.open(fileobj=file) as tar:
            tar.extractall(target, filter="data")
    return target


def _compare(base: dict[str, Any], new: dict[str, Any]) -> bool:
    same = True
    for name in base:
        old, now = base[name], new[name]
        match = old["digest"] == now["digest"]
        same &= match
        renamed = sorted(set(old["tensors"]) ^ set(now["tensors"]))
        note = f"  (state-dict keys differ: {len(renamed)}, e.g. {renamed[:2]})" if renamed else ""
        print(f"{name:28s} {'same' if match else 'DIFFERENT'}  {old['digest'][:16]} {now['digest'][:16]}{note}")
        if not match:
            changed = [
                key for key in old["tensors"] if now["tensors"].get(key, old["tensors"][key]) != old["tensors"][key]
            ]
            print(f"{'':28s} tensors that differ: {changed[:6]}")
    return same


def add_tree_arguments(parser: argparse.ArgumentParser) -> None:
    """The two source trees of a before/after comparison: ``--base`` or ``--base-rev``, and ``--new``."""
    parser.add_argument("--base", type=pathlib.Path, help="the checkout before the change")
    parser.add_argument("--base-rev", help="or a commit of this repository, exported with git archive")
    parser.add_argument("--new", type=pathlib.Path, default=REPO, help="the checkout after it (default: this one)")
    parser.add_argument("--worker", type=pathlib.Path, help=argparse.SUPPRESS)


def trees(args: argparse.Namespace, parser: argparse.ArgumentParser) -> tuple[pathlib.Path, pathlib.Path]:
    """The base and new trees that :func:`add_tree_arguments`' options name (a ``--base-rev`` exported)."""
    if (args.base is None) == (args.base_rev is None):
        parser.error("give the base as --base PATH or --base-rev REV")
    return (args.base or _export(args.base_rev)).resolve(), args.new.resolve()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_tree_arguments(parser)
    parser.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    parser.add_argument("--timesteps", type=int, default=1500)
    args = parser.parse_args()
    if args.worker is not None:
        _worker(args.worker.resolve(), args.cases, args.timesteps)
        return
    base_tree, new_tree = trees(args, parser)
    start = time.perf_counter()
    base, new = _hashes(base_tree, args.cases, args.timesteps), _hashes(new_tree, args.cases, args.timesteps)
    print(f"base {base_tree}\nnew  {new_tree}\nlearn({args.timesteps}) per case, {time.perf_counter() - start:.0f} s\n")
    same = _compare(base, new)
    print("\nevery case: the same parameters" if same else "\nsome case differs")
    sys.exit(0 if same else 1)


if __name__ == "__main__":
    main()
