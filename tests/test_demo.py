"""``make demo`` (examples/speaker_listener.py): its options, its use of the YAML entries, and a tiny run."""

import importlib.util
import json
import pathlib

import pytest
import yaml

from sb3_maddpg.zoo.registration import hyperparams_file

ROOT = pathlib.Path(__file__).resolve().parents[1]
SPEAKER_LISTENER = "sb3_maddpg/SimpleSpeakerListener-v0"


@pytest.fixture(scope="module")
def demo():
    spec = importlib.util.spec_from_file_location("speaker_listener_demo", ROOT / "examples" / "speaker_listener.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def entry(algo: str) -> dict:
    return yaml.safe_load(hyperparams_file(algo).read_text())[SPEAKER_LISTENER]


def test_iddpg_entry_is_maddpgs_without_the_team_critic():
    """The demo compares the algorithms alone: IDDPG's entry is MADDPG's but for the option IDDPG lacks."""
    maddpg, iddpg = entry("maddpg"), entry("iddpg")
    assert maddpg.pop("policy_kwargs").replace(", team_critic=True", "") == iddpg.pop("policy_kwargs")
    assert maddpg == iddpg


def test_default_budget_is_the_entries_and_quick_is_smaller(demo):
    args = demo.parse_args([])
    assert args.timesteps is None and args.jobs == 2 and args.threads == 1 and args.eval_episodes >= 100
    assert demo.parse_args(["--quick"]).timesteps == demo.QUICK_TIMESTEPS < entry("maddpg")["n_timesteps"]
    assert demo.parse_args(["--timesteps", "5000"]).timesteps == 5000


def test_training_goes_through_the_command_line_with_the_entries(demo, tmp_path):
    args = demo.parse_args(["--out", str(tmp_path), "--params", "batch_size:64"])
    command = demo.train_command("iddpg", args, budget=832_000)
    assert command[1:6] == ["-m", "sb3_maddpg.zoo", "train", "--algo", "iddpg"]
    assert command[command.index("--env") + 1] == SPEAKER_LISTENER
    assert "-n" not in command  # the entry's n_timesteps
    assert command[command.index("--eval-freq") + 1] == str(832_000 // args.curve_points)
    assert command[-2:] == ["-params", "batch_size:64"]
    assert command[command.index("--num-threads") + 1] == "1"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--eval-episodes", "50"], "--eval-episodes must be at least 100"),
        (["--timesteps", "0"], "--timesteps must be at least 1"),
        (["--jobs", "0"], "--jobs must be at least 1"),
        (["--seed", "-1"], "--seed must be 0 or more"),
        (["--seed", "9990"], "raise --episode-seed"),
        (["--quick", "--timesteps", "1000"], "not allowed with argument"),
    ],
)
def test_bad_options_are_refused_with_a_reason(demo, capsys, argv, message):
    with pytest.raises(SystemExit):
        demo.parse_args(argv)
    assert message in capsys.readouterr().err


def test_a_tiny_run_trains_both_side_by_side_and_writes_the_table_and_files(demo, tmp_path, capsys):
    """Seconds: 640 steps (10 vector steps of 64 worlds) each, through ``sb3-maddpg train``."""
    argv = ["--timesteps", "640", "--curve-points", "2", "--curve-episodes", "1", "--eval-episodes", "100"]
    demo.main([*argv, "--out", str(tmp_path), "--params", "learning_starts:128", "batch_size:32"])
    printed = capsys.readouterr().out
    for row in ("MADDPG", "IDDPG", "random"):
        assert any(line.startswith(row) for line in printed.splitlines()), printed
    assert "84.0%" in printed and "32.0%" in printed
    record = json.loads((tmp_path / "results.json").read_text())
    assert set(record["results"]) == {"maddpg", "iddpg", "random"}
    for algo in ("maddpg", "iddpg"):
        assert record["runs"][algo]["steps"] == 640 and record["runs"][algo]["updates"] == 8
        assert record["curves"][algo]["timesteps"] == [320, 640]
    assert (tmp_path / "learning_curve.png").stat().st_size > 0
    assert (tmp_path / "maddpg_episode.gif").stat().st_size > 0
