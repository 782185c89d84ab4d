"""The rl-zoo3 integration end to end: ``sb3-maddpg train|enjoy|record_video|plots``, the YAML files, Optuna.

Most commands run in-process through :func:`sb3_maddpg.zoo.cli.main` (rl-zoo3 reads ``sys.argv``,
which ``main`` sets); the shared-study tests start real worker processes.
"""

import argparse
import importlib.metadata
import os
import pickle
import re
import subprocess
import sys
import uuid

import gymnasium as gym
import numpy as np
import optuna
import pytest
import rl_zoo3.utils
import yaml
from rl_zoo3.exp_manager import ExperimentManager
from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise
from torch import nn

from sb3_maddpg import IDDPG, MADDPG
from sb3_maddpg.common.vec_env import BatchedVecEnv
from sb3_maddpg.envs import env_ids
from sb3_maddpg.zoo import cli, experiment, presets, registration, samplers

ENV = "sb3_maddpg/SimpleSpread-v0"
DASHED = "sb3_maddpg-SimpleSpread-v0"
TINY = ["learning_starts:50", "batch_size:32", "buffer_size:2000"]
WORKER_TIMEOUT = 120


def zoo(*args: str) -> None:
    cli.main([str(arg) for arg in args])


def read_yaml(algo: str) -> dict:
    return yaml.safe_load(registration.hyperparams_file(algo).read_text())


def run_folders(log_folder, algo="maddpg"):
    return sorted((log_folder / algo).glob(f"{DASHED}_*"), key=lambda p: int(p.name.rsplit("_", 1)[1]))


# -- the YAML files --------------------------------------------------------------------------------------
@pytest.mark.parametrize("algo", ["maddpg", "iddpg", "matd3"])
def test_yaml_covers_every_env_and_logs_success_where_the_env_has_it(algo):
    entries = read_yaml(algo)
    assert set(entries) == {*env_ids(), "paper", "batched"}
    for name, entry in entries.items():
        if name == "batched":  # an overlay of the id's entry (--preset batched), not a whole entry
            assert set(entry) == {"n_timesteps", "n_envs", "train_freq", "gradient_steps", "learning_rate"}
            continue
        assert entry["policy"] == "MlpPolicy" and entry["n_timesteps"] > 0, name
        if name == "paper":
            assert "monitor_kwargs" not in entry  # a preset for every env, with or without success
            continue
        # Monitor raises on an info keyword an env does not set: is_success only where the env sets it.
        has_success = gym.make(name).unwrapped.success_metric is not None
        expected = {"info_keywords": ("is_success",)} if has_success else None
        assert (eval(entry["monitor_kwargs"]) if "monitor_kwargs" in entry else None) == expected, name


@pytest.mark.parametrize("algo", ["maddpg", "iddpg", "matd3"])
def test_paper_entry_equals_the_python_preset(algo):
    paper = read_yaml(algo)["paper"]
    assert paper.pop("n_timesteps") == presets.PAPER_TIMESTEPS
    assert paper.pop("env_kwargs") == presets.PAPER_ENV_KWARGS
    assert paper.pop("policy") == "MlpPolicy"
    paper["policy_kwargs"] = eval(paper["policy_kwargs"], {"nn": nn})
    assert paper == presets.PAPER_HYPERPARAMS


def test_speaker_listener_entry_is_the_time_to_headline_run_on_batched_worlds():
    """``benchmarks/time_to_headline.py``'s run (docs/results/notes/speaker_listener.rst): the relaxed moves, delayed
    actors, one team critic (no twin), 2 x 256 critics and 2 x 128 actors, 64 worlds, 13,000 updates, a
    discount of 0.8, normalised observations."""
    entry = read_yaml("maddpg")["sb3_maddpg/SimpleSpeakerListener-v0"]
    policy_kwargs = eval(entry.pop("policy_kwargs"), {"nn": nn})
    assert policy_kwargs == {
        "net_arch": {"pi": [128, 128], "qf": [256, 256]},
        "activation_fn": nn.ReLU,
        "simplex_actions": True,
        "team_critic": True,
    }
    assert entry["policy_delay"] == presets.TD3_OPTIONS["policy_delay"]
    assert "target_policy_noise" not in entry  # it does not apply to simplex actions
    assert entry["batch_size"] == presets.PAPER_HYPERPARAMS["batch_size"]
    assert (entry["n_envs"], entry["train_freq"], entry["gradient_steps"]) == (64, 1, 1)
    assert entry["learning_rate"] == "lin_1e-3_1e-4"
    assert entry["n_timesteps"] == 64 * 13_000
    assert entry["gamma"] == 0.8
    assert eval(entry["normalize"]) == {"norm_obs": True, "norm_reward": False}


def test_zoo_reads_a_learning_rate_from_start_to_end(tmp_path):
    """rl-zoo3 alone cannot split ``lin_1e-3_1e-4``; the package's algorithms read it as 1e-3 falling to 1e-4."""
    zoo("train", "--algo", "maddpg", "--env", ENV, "-f", tmp_path, "-n", 100, "--eval-freq", -1, "--seed", 0,
        "-params", "learning_rate:'lin_1e-3_1e-4'", *TINY)  # fmt: skip
    model = MADDPG.load(tmp_path / "maddpg" / f"{DASHED}_1" / f"{DASHED}.zip")
    assert model.lr_schedule(1.0) == pytest.approx(1e-3) and model.lr_schedule(0.0) == pytest.approx(1e-4)


def test_the_python_preset_builds_the_paper_model():
    model = MADDPG("MlpPolicy", gym.make(ENV, **presets.PAPER_ENV_KWARGS), **presets.PAPER_HYPERPARAMS)
    assert (model.learning_starts, model.batch_size, model.train_freq.frequency) == (25_600, 1024, 100)
    assert model.policy.net_arch == [64, 64] and model.policy.activation_fn is nn.ReLU


@pytest.mark.parametrize("algo", ["maddpg", "iddpg", "matd3"])
def test_every_entry_builds_and_trains(tmp_path, algo):
    """The experiment manager of ``sb3-maddpg train`` (rl-zoo3's, which reads ``lin_<start>_<end>`` too) reads
    each entry, builds the model and takes a few gradient steps."""
    registration.register()
    entries = read_yaml(algo)
    for env_id in env_ids():
        manager = experiment.ExperimentManager(
            argparse.Namespace(),
            algo,
            env_id,
            str(tmp_path / "logs"),
            n_timesteps=40,
            eval_freq=-1,
            # A small buffer (with a batch that fits it) and warm-up; every other value is the entry's.
            hyperparams={"buffer_size": 100, "batch_size": 32, "learning_starts": 24},
            config=str(registration.hyperparams_file(algo)),
            seed=0,
            log_interval=-1,
            verbose=0,
        )
        model, saved = manager.setup_experiment()
        assert type(model) is registration.ZOO_ALGOS[algo], env_id
        assert saved["learning_rate"] == entries[env_id]["learning_rate"], env_id
        manager.learn(model)
        n_envs = entries[env_id].get("n_envs", 1)  # 40 steps, in whole vector steps
        assert model.num_timesteps == -(-40 // n_envs) * n_envs and model._n_updates > 0, env_id


@pytest.mark.parametrize("algo", ["maddpg", "iddpg"])
def test_preset_paper_reaches_the_model(tmp_path, algo, monkeypatch):
    built = {}
    real_setup = ExperimentManager.setup_experiment

    def setup_and_stop(self):
        built["model"], built["config"] = real_setup(self)
        return None, None  # rl-zoo3 then neither trains nor saves

    monkeypatch.setattr(ExperimentManager, "setup_experiment", setup_and_stop)
    zoo("train", "--algo", algo, "--env", ENV, "-f", tmp_path, "--preset", "paper", "-params", "learning_starts:100")
    model, config = built["model"], built["config"]
    assert isinstance(model, registration.ZOO_ALGOS[algo])
    assert (model.lr_schedule(1.0), model.gamma, model.tau, model.batch_size) == (1e-2, 0.95, 0.01, 1024)
    assert (model.train_freq.frequency, model.gradient_steps, model.max_grad_norm) == (100, 1, 0.5)
    assert (model.actor_reg, model.gumbel_estimator, model.gumbel_temperature) == (1e-3, "soft", 1.0)
    assert model.policy.net_arch == [64, 64] and model.policy.activation_fn is nn.ReLU
    assert model.learning_starts == 100  # the user's -params win over the preset's 25,600
    assert config["env_kwargs"] == {"max_cycles": 25}


@pytest.mark.parametrize("preset", [None, "batched"])
def test_speaker_listener_entry_and_the_batched_preset_build_batched_runs(tmp_path, monkeypatch, preset):
    """The id's entry (``benchmarks/time_to_headline.py``'s run: 64 batched worlds, a team critic) and the
    ``batched`` preset over it (32 worlds): one update per vector step, the learning rate falling from 1e-3
    to 1e-4 (docs/results/notes/speaker_listener.rst)."""
    built = {}
    real_setup = ExperimentManager.setup_experiment

    def setup_and_stop(self):
        built["model"], _ = real_setup(self)
        built["n_timesteps"] = self.n_timesteps
        return None, None

    monkeypatch.setattr(ExperimentManager, "setup_experiment", setup_and_stop)
    zoo("train", "--algo", "maddpg", "--env", SPEAKER, "-f", tmp_path, *(["--preset", preset] if preset else []))
    model = built["model"]
    n_envs, n_timesteps = (32, 480_000) if preset else (64, 832_000)
    normalized = model.get_vec_normalize_env()
    assert normalized.norm_obs and not normalized.norm_reward
    assert isinstance(normalized.venv, BatchedVecEnv) and model.n_envs == n_envs
    assert built["n_timesteps"] == n_timesteps
    assert (model.train_freq.frequency, model.gradient_steps, model.batch_size, model.policy_delay) == (1, 1, 1024, 2)
    assert model.lr_schedule(1.0) == pytest.approx(1e-3) and model.lr_schedule(0.0) == pytest.approx(1e-4)
    assert model.policy.simplex_actions and model.policy.n_critics == 1 and model.policy.team_critic
    assert model.gamma == 0.8
    assert model.policy.net_arch == {"pi": [128, 128], "qf": [256, 256]}


# -- the command line ------------------------------------------------------------------------------------
def test_console_script_is_declared():
    (script,) = [e for e in importlib.metadata.entry_points(group="console_scripts") if e.name == "sb3-maddpg"]
    assert script.value == "sb3_maddpg.zoo.cli:main"


def test_train_arguments_are_completed_and_user_values_win():
    argv = cli._prepare_train(["--env", ENV, "--preset", "paper", "-params", "learning_rate:0.5"])
    conf = argv[argv.index("--conf-file") + 1]
    assert argv[:2] == ["--algo", "maddpg"] and conf.endswith(os.path.join("hyperparams", "maddpg.yml"))
    assert argv[argv.index("--gym-packages") + 1] == "sb3_maddpg" and "--preset" not in argv
    params = argv[argv.index("-params") + 1 :]
    assert params[-1] == "learning_rate:0.5" and "learning_rate:0.01" in params  # the last value is kept
    argv = cli._prepare_train(["--algo=iddpg", "--env", ENV, "-conf", "mine.yml"])
    assert argv[-1] == "mine.yml" and "iddpg.yml" in argv[argv.index("--conf-file") + 1]  # argparse keeps the last
    assert "--conf-file" not in cli._prepare_train(["--algo", "td3", "--env", ENV])  # not ours: rl-zoo3's own YAML
    with pytest.raises(SystemExit, match="no preset 'fast'"):
        cli._prepare_train(["--env", ENV, "--preset", "fast"])


def test_plot_env_ids_become_folder_names():
    argv = cli._map_option_values(
        ["-a", "maddpg", "-e", ENV, "sb3_maddpg/SimpleTag-v0", "-f", "logs"], ("-e",), cli.dashed_env_name
    )
    assert argv == ["-a", "maddpg", "-e", DASHED, "sb3_maddpg-SimpleTag-v0", "-f", "logs"]


def test_unknown_command_names_the_choices():
    with pytest.raises(SystemExit, match="choose one of train, enjoy"):
        zoo("fly")


def test_threads_follow_the_environment_variable(monkeypatch):
    import torch as th

    monkeypatch.setenv(cli.THREADS_ENV_VAR, "2")
    cli._set_threads()
    assert th.get_num_threads() == 2
    monkeypatch.setenv(cli.THREADS_ENV_VAR, "many")
    with pytest.raises(SystemExit, match="whole number"):
        cli._set_threads()
    monkeypatch.delenv(cli.THREADS_ENV_VAR)
    cli._set_threads()
    assert th.get_num_threads() == 1


# -- train, resume, enjoy, record_video, plots -------------------------------------------------------------
@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """One run (every checkpointing option) and its resumption, both with evaluations at 200 and 400 steps."""
    root = tmp_path_factory.mktemp("zoo")
    common = ["--env", ENV, "-f", root / "logs", "-n", 400, "--eval-freq", 200, "--eval-episodes", 2, "--seed", 0]
    # One env, so that the checkpoints fall on the steps named below (the entry steps 64 batched worlds).
    zoo("train", "--algo", "maddpg", *common, "--save-freq", 200, "--save-replay-buffer", "-tb", root / "tb",
        "-params", *TINY, "n_envs:1")  # fmt: skip
    first = run_folders(root / "logs")[-1]
    zoo("train", *common, "--save-replay-buffer", "-i", first / f"{DASHED}.zip", "-params", "learning_starts:0",
        "n_envs:1")  # fmt: skip
    return root, first, run_folders(root / "logs")[-1]


def test_train_writes_models_checkpoints_buffer_logs(trained):
    root, first, _ = trained
    for name in (f"{DASHED}.zip", "best_model.zip", "rl_model_200_steps.zip", "rl_model_400_steps.zip",
                 "replay_buffer.pkl", "evaluations.npz", "0.monitor.csv"):  # fmt: skip
        assert (first / name).is_file(), name
    config = yaml.load((first / DASHED / "config.yml").read_text(), Loader=yaml.UnsafeLoader)
    assert config["policy_kwargs"] == read_yaml("maddpg")[ENV]["policy_kwargs"]  # found without --conf-file
    assert config["learning_starts"] == 50
    assert list((root / "tb" / DASHED).glob("MADDPG_1/events.out.tfevents.*"))
    model = MADDPG.load(first / f"{DASHED}.zip")
    assert model.num_timesteps == 400 and model.seed == 0


def test_resume_keeps_training_the_same_model(trained):
    _, first, resumed = trained
    before, after = MADDPG.load(first / f"{DASHED}.zip"), MADDPG.load(resumed / f"{DASHED}.zip")
    # learning_starts:0 trains from the first step: one more update every train_freq of the 400 steps.
    assert after._n_updates == before._n_updates + 400 // read_yaml("maddpg")[ENV]["train_freq"]
    after.load_replay_buffer(resumed / "replay_buffer.pkl")
    assert after.replay_buffer.size() == 800  # the first run's transitions were reloaded


def test_enjoy_plays_the_latest_run(trained, capsys, monkeypatch):
    root, *_ = trained
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")  # enjoy renders (render_mode="human"): headless here
    zoo("enjoy", "--env", ENV, "-f", root / "logs", "-n", 50, "--seed", 1)
    out = capsys.readouterr().out
    assert "2 Episodes" in out and "Mean episode length: 25.00" in out
    assert isinstance(rl_zoo3.utils.ALGOS["maddpg"], registration._PlaybackLoader)  # no training-size buffer


def test_enjoy_shows_each_step_in_a_window_unless_told_not_to(trained, monkeypatch):
    from sb3_maddpg.envs import rendering

    root, *_ = trained
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    shown = []
    real_show = rendering.HumanWindow.show

    def show(self, draw):
        real_show(self, draw)
        shown.append(self.frames_shown)

    monkeypatch.setattr(rendering.HumanWindow, "show", show)
    zoo("enjoy", "--env", ENV, "-f", root / "logs", "-n", 30, "--seed", 1)
    # One frame per state: the reset, 30 steps (rl-zoo3's render() after each step draws nothing new), a reset.
    assert shown and max(shown) == 32
    shown.clear()
    zoo("enjoy", "--env", ENV, "-f", root / "logs", "-n", 30, "--seed", 1, "--no-render")
    assert not shown


def test_playback_loads_without_a_training_size_buffer(trained):
    _, first, _ = trained
    loader = registration._PlaybackLoader(MADDPG)
    model = loader.load(first / f"{DASHED}.zip")
    assert type(model) is MADDPG and model.replay_buffer is None  # no env: nothing to store
    # enjoy loads with an env: without the playback loader that reserves the training-size buffer.
    assert MADDPG.load(first / f"{DASHED}.zip", env=gym.make(ENV)).replay_buffer.buffer_size == 2000
    assert loader.load(first / f"{DASHED}.zip", env=gym.make(ENV)).replay_buffer.buffer_size == 1


def test_record_video_writes_a_file(trained):
    root, *_ = trained
    zoo("record_video", "--env", ENV, "-f", root / "logs", "-n", 30, "-o", root / "videos", "--exp-id", 1)
    (video,) = (root / "videos").glob("*.mp4")
    assert video.stat().st_size > 1000


def test_plots_write_pngs(trained):
    import matplotlib.pyplot as plt

    root, *_ = trained
    out = root / "plots"
    zoo("plot_train", "-a", "maddpg", "-e", ENV, "-f", root / "logs", "-w", 4, "--save-figure", out / "train.png")
    zoo("all_plots", "-a", "maddpg", "-e", ENV, "-f", root / "logs", "-o", out / "results", "--no-display",
        "--save-figure", out / "evals.png")  # fmt: skip
    with open(out / "results.pkl", "rb") as file:
        results = pickle.load(file)
    (curve,) = results[DASHED].values()  # the env id was turned into the folder name
    assert curve["last_evals"].shape == (2,) and list(curve["timesteps"]) == [200, 400]
    zoo("plot_from_file", "-i", out / "results.pkl", "-o", out / "from_file.png", "--format", "png")
    plt.close("all")
    for name in ("train.png", "evals.png", "from_file.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name


def test_subproc_vec_env(tmp_path):
    zoo("train", "--algo", "iddpg", "--env", ENV, "-f", tmp_path, "-n", 100, "--eval-freq", -1, "--vec-env", "subproc",
        "--seed", 0, "-params", "n_envs:2", *TINY)  # fmt: skip
    model = IDDPG.load(tmp_path / "iddpg" / f"{DASHED}_1" / f"{DASHED}.zip")
    assert model.num_timesteps >= 100 and model.n_envs == 2  # rollouts of train_freq steps in each env


# -- Optuna ---------------------------------------------------------------------------------------------
OPTIMIZE = ["--optimize", "--sampler", "random", "--pruner", "none", "--no-optim-plots", "-n", 100,
            "--n-evaluations", 1, "--eval-episodes", 1, "-params", *TINY]  # fmt: skip


FIXED_COMMON = dict(
    learning_rate=1e-3, one_minus_gamma=0.01, tau=0.01, batch_size_pow=7, net_arch="medium", train_freq=4
)
FIXED_CONTINUOUS = dict(FIXED_COMMON, exploration_noise=0.2)
FIXED_DISCRETE = dict(FIXED_COMMON, gumbel_estimator="straight_through", gumbel_temperature=0.6)


def test_samplers_tune_noise_or_gumbel_by_action_space():
    continuous = samplers.sample_maddpg_params(optuna.trial.FixedTrial(FIXED_CONTINUOUS), 3, 1, {})
    assert continuous["exploration_noise"] == 0.2 and "gumbel_temperature" not in continuous
    assert continuous["gamma"] == pytest.approx(0.99) and continuous["batch_size"] == 128
    assert continuous["policy_kwargs"]["net_arch"] == [128, 128]
    discrete = samplers.sample_maddpg_params(optuna.trial.FixedTrial(FIXED_DISCRETE), 0, 1, {})
    assert discrete["gumbel_estimator"] == "straight_through" and "exploration_noise" not in discrete
    # --trial-id reloads through the converter: YAML-style strings, evaluated like the YAML's.
    reloaded = samplers.convert_maddpg_params(FIXED_CONTINUOUS)
    assert reloaded["policy_kwargs"] == "dict(net_arch=[128, 128], activation_fn=nn.ReLU)"


def test_optimize_two_trials_then_reload_one(tmp_path):
    storage, logs = str(tmp_path / "study.log"), tmp_path / "logs"
    zoo("train", "--algo", "maddpg", "--env", ENV, "-f", logs, "--storage", storage, "--study-name", "s",
        "--n-trials", 2, "--env-kwargs", "continuous_actions:False", *OPTIMIZE)  # fmt: skip
    journal = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(storage))
    study = optuna.load_study(study_name="s", storage=journal)
    trials = study.get_trials(states=[optuna.trial.TrialState.COMPLETE])
    assert len(trials) == 2 and "gumbel_temperature" in trials[1].params  # discrete actions: Gumbel tuned
    assert list(logs.glob("maddpg/report_*.csv"))

    # --trial-id 0 is ignored by rl-zoo3 (it tests `if trial_id`), so reload trial 1.
    zoo("train", "--algo", "maddpg", "--env", ENV, "-f", logs, "--storage", storage, "--study-name", "s",
        "--trial-id", 1, "-n", 50, "--eval-freq", -1, "--env-kwargs", "continuous_actions:False",
        "-params", *TINY)  # fmt: skip
    params = trials[1].params
    model = MADDPG.load(run_folders(logs)[-1] / f"{DASHED}.zip")
    assert model.gamma == pytest.approx(1 - params["one_minus_gamma"]) and model.batch_size == 32  # -params win
    assert model.gumbel_temperature == pytest.approx(params["gumbel_temperature"])
    assert model.policy.net_arch == samplers.NET_ARCHS[params["net_arch"]]


def _two_workers_share_one_study(tmp_path, storage: str) -> optuna.Study:
    name = f"zoo-test-{uuid.uuid4().hex[:8]}"
    command = [sys.executable, "-m", "sb3_maddpg.zoo", "train", "--algo", "iddpg", "--env", ENV, "-f",
               str(tmp_path / "logs"), "--storage", storage, "--study-name", name, "--n-trials", "1",
               *map(str, OPTIMIZE)]  # fmt: skip
    env = {**os.environ, "SB3_MADDPG_NUM_THREADS": "1"}
    workers = [subprocess.Popen([*command, "--seed", str(seed)], env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True) for seed in (1, 2)]  # fmt: skip
    outputs = []
    try:
        for worker in workers:
            outputs.append(worker.communicate(timeout=WORKER_TIMEOUT)[0])
    finally:
        for worker in workers:
            worker.kill()
    for worker, output in zip(workers, outputs, strict=True):
        assert worker.returncode == 0, output[-3000:]
    if storage.endswith(".log"):
        storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(storage))
    study = optuna.load_study(study_name=name, storage=storage)
    assert len(study.get_trials(states=[optuna.trial.TrialState.COMPLETE])) == 2
    assert len(study.trials) == 2
    return study


def test_two_processes_share_a_journal_study(tmp_path):
    _two_workers_share_one_study(tmp_path, str(tmp_path / "journal.log"))


@pytest.fixture
def fresh_postgres_database():
    """A new, empty database on the server of ``SB3_MADDPG_POSTGRES_URL`` (dropped afterwards).

    Empty, so that the two workers also race to create Optuna's tables, as on a first real run.
    """
    url = os.environ.get("SB3_MADDPG_POSTGRES_URL")
    if not url:
        pytest.skip("SB3_MADDPG_POSTGRES_URL is not set (.ci/start_postgres.sh starts a server and prints it)")
    import sqlalchemy

    server = sqlalchemy.make_url(url)
    name = f"sb3_maddpg_test_{uuid.uuid4().hex[:8]}"
    admin = sqlalchemy.create_engine(server, isolation_level="AUTOCOMMIT")
    with admin.connect() as connection:
        connection.execute(sqlalchemy.text(f"CREATE DATABASE {name}"))
    yield server.set(database=name).render_as_string(hide_password=False)
    with admin.connect() as connection:
        connection.execute(sqlalchemy.text(f"DROP DATABASE IF EXISTS {name} WITH (FORCE)"))
    admin.dispose()


@pytest.mark.postgres
def test_two_processes_share_a_postgres_study(tmp_path, fresh_postgres_database):
    _two_workers_share_one_study(tmp_path, fresh_postgres_database)


# -- metrics, noise and rl-zoo3's internals ------------------------------------------------------------
SPEAKER = "sb3_maddpg/SimpleSpeakerListener-v0"
SPEAKER_DASHED = "sb3_maddpg-SimpleSpeakerListener-v0"


def test_cli_evaluates_once_with_the_task_metrics_and_plots_them(tmp_path, monkeypatch, capsys):
    import matplotlib.pyplot as plt

    from sb3_maddpg.common import callbacks

    calls = []
    real_evaluate = callbacks.evaluate_policy
    monkeypatch.setattr(callbacks, "evaluate_policy", lambda *a, **k: calls.append(1) or real_evaluate(*a, **k))
    logs = tmp_path / "logs"
    zoo("train", "--env", SPEAKER, "-f", logs, "-n", 150, "--eval-freq", 75, "--eval-episodes", 2, "--seed", 0,
        "-params", *TINY, "n_envs:1")  # fmt: skip
    assert len(calls) == 2  # rl-zoo3's EvalCallback is ours: one evaluation per --eval-freq, not two
    assert "target_touched=" in capsys.readouterr().out
    (run,) = (logs / "maddpg").glob(f"{SPEAKER_DASHED}_*")
    log = np.load(run / "evaluations.npz")
    assert list(log["timesteps"]) == [75, 150]
    for key in ("results", "successes", "target_touched", "target_distance"):
        assert log[key].shape == (2, 2), key
    header = (run / "0.monitor.csv").read_text().splitlines()[1]
    assert header.split(",")[-1] == "is_success"  # monitor_kwargs of the YAML entry

    out = tmp_path / "plots"
    zoo("plot_train", "-a", "maddpg", "-e", SPEAKER, "-f", logs, "-y", "success", "-w", 2,
        "--save-figure", out / "success.png")  # fmt: skip
    zoo("all_plots", "-a", "maddpg", "-e", SPEAKER, "-f", logs, "-k", "target_touched", "-o", out / "touched",
        "--no-display", "--save-figure", out / "touched.png")  # fmt: skip
    plt.close("all")
    with open(out / "touched.pkl", "rb") as file:
        (curve,) = pickle.load(file)[SPEAKER_DASHED].values()
    np.testing.assert_allclose(curve["mean"], log["target_touched"].mean(axis=1))
    assert (out / "success.png").read_bytes()[:4] == b"\x89PNG" and (out / "touched.png").is_file()


def _manager(tmp_path, env_id, **kwargs):
    return ExperimentManager(
        argparse.Namespace(), "maddpg", env_id, str(tmp_path / "logs"), n_timesteps=60, eval_freq=-1,
        config=str(registration.hyperparams_file("maddpg")), seed=0, log_interval=-1, verbose=0, **kwargs,
    )  # fmt: skip


@pytest.mark.parametrize("noise_type", ["normal", "ornstein-uhlenbeck"])
def test_zoo_noise_keys_give_noise_shaped_per_agent(tmp_path, noise_type):
    registration.register()
    hyperparams = {"noise_type": noise_type, "noise_std": 0.3, "learning_starts": 20, "buffer_size": 200}
    hyperparams.update(batch_size=32, n_envs=1)  # one env: noise of (1, n_agents, act_dim) rows
    model, saved = _manager(tmp_path, ENV, hyperparams=hyperparams).setup_experiment()
    shape = model.action_space.shape  # (3 agents, 5)
    assert model.action_noise().shape == shape and np.all(model.action_noise._sigma == np.float32(0.3))
    assert isinstance(model.action_noise, OrnsteinUhlenbeckActionNoise) == (noise_type != "normal")
    assert saved["noise_type"] == noise_type  # config.yml keeps rl-zoo3's keys
    model.learn(60)  # SB3 adds the noise to (n_envs, n_agents, act_dim) actions
    path = tmp_path / "model.zip"
    model.save(path)
    # Continuing training (-i) loads with the noise rl-zoo3 built again: shaped the same way.
    resumed, _ = _manager(tmp_path, ENV, hyperparams=hyperparams, trained_agent=str(path)).setup_experiment()
    assert resumed.action_noise().shape == shape


def test_per_agent_noise_leaves_other_noise_alone():
    box = gym.spaces.Box(-1, 1, (2, 3))
    shaped = NormalActionNoise(np.zeros((2, 3)), np.ones((2, 3)))
    assert registration.per_agent_noise(shaped, box) is shaped and registration.per_agent_noise(None, box) is None
    per_agent = registration.per_agent_noise(NormalActionNoise(np.zeros(2), np.array([0.1, 0.2])), box)
    np.testing.assert_array_equal(per_agent._sigma, np.float32([[0.1] * 3, [0.2] * 3]))


@pytest.mark.parametrize(
    ("module", "name"),
    [
        ("rl_zoo3.utils", "ALGOS"),
        ("rl_zoo3.hyperparams_opt", "HYPERPARAMS_SAMPLER"),
        ("rl_zoo3.exp_manager", "EvalCallback"),
    ],
)
def test_a_moved_rl_zoo3_internal_names_the_supported_versions(monkeypatch, module, name):
    import importlib

    monkeypatch.delattr(importlib.import_module(module), name)
    supported = registration.supported_rl_zoo3()
    assert supported.startswith(">=")  # read from the package's requirements
    with pytest.raises(RuntimeError, match=rf"{module}.{name}.*supports rl-zoo3 {re.escape(supported)}"):
        registration.register()


def test_yaml_callback_entry_evaluates_by_env_id(tmp_path):
    entry = dict(read_yaml("maddpg")[SPEAKER], n_timesteps=60, learning_starts=20, buffer_size=200, n_envs=1)
    entry["batch_size"] = 32
    kwargs = {"eval_env": SPEAKER, "eval_freq": 30, "n_eval_episodes": 1, "log_path": str(tmp_path / "evals")}
    entry["callback"] = [{"sb3_maddpg.common.callbacks.MetricsEvalCallback": kwargs}]
    conf = tmp_path / "conf.yml"
    conf.write_text(yaml.safe_dump({SPEAKER: entry}))
    zoo("train", "--env", SPEAKER, "-f", tmp_path / "logs", "--conf-file", conf, "--eval-freq", -1, "--seed", 0)
    log = np.load(tmp_path / "evals" / "evaluations.npz")
    assert list(log["timesteps"]) == [0, 30, 60] and log["target_touched"].shape == (3, 1)


def test_rl_zoo3s_own_manager_reads_the_packaged_learning_rate_schedules(tmp_path):
    """rl-zoo3 splits "lin_<start>" once; after register() its own ExperimentManager passes this package's
    "lin_<start>_<end>" on to the algorithm, which reads it (the speaker-listener entry's 1e-3 to 1e-4)."""
    registration.register()
    hyperparams = {"n_envs": 1, "learning_starts": 20, "buffer_size": 200, "batch_size": 32}
    model, saved = _manager(tmp_path, "sb3_maddpg/SimpleSpeakerListener-v0", hyperparams=hyperparams).setup_experiment()
    assert saved["learning_rate"] == "lin_1e-3_1e-4"
    assert model.lr_schedule(1.0) == pytest.approx(1e-3) and model.lr_schedule(0.0) == pytest.approx(1e-4)
