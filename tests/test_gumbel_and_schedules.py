import pytest
import torch as th

from sb3_maddpg.common.gumbel import sample_categorical, sample_gumbel_softmax
from sb3_maddpg.common.schedules import ExponentialSchedule, make_schedule


@pytest.mark.parametrize("estimator", ["soft", "straight_through"])
def test_gumbel_softmax_is_a_distribution_with_gradient(estimator):
    logits = th.randn(4, 6, requires_grad=True)
    sample = sample_gumbel_softmax(logits, temperature=0.7, estimator=estimator)
    assert th.allclose(sample.sum(-1), th.ones(4))
    (sample * th.arange(6.0)).sum().backward()
    assert logits.grad is not None and logits.grad.abs().sum() > 0


def test_straight_through_is_one_hot_forward():
    sample = sample_gumbel_softmax(th.randn(50, 5), 1.0, "straight_through")
    assert set(sample.unique().tolist()) <= {0.0, 1.0}


def test_low_temperature_soft_sample_is_nearly_one_hot():
    th.manual_seed(0)
    sample = sample_gumbel_softmax(th.randn(200, 5), 0.05, "soft")
    assert sample.max(-1).values.mean() > 0.95


def test_categorical_samples_follow_softmax():
    th.manual_seed(0)
    logits = th.log(th.tensor([0.7, 0.2, 0.1])).expand(20000, 3)
    freq = th.bincount(sample_categorical(logits), minlength=3).float() / 20000
    assert th.allclose(freq, th.tensor([0.7, 0.2, 0.1]), atol=0.02)


def test_bad_estimator_and_temperature():
    with pytest.raises(ValueError, match="estimator"):
        sample_gumbel_softmax(th.zeros(1, 2), 1.0, "hard")
    with pytest.raises(ValueError, match="positive"):
        sample_gumbel_softmax(th.zeros(1, 2), 0.0)


def test_schedules():
    assert make_schedule(0.5)(0.3) == 0.5
    assert make_schedule("0.7")(0.0) == 0.7
    linear = make_schedule("lin_1.0_0.5")
    assert linear(1.0) == 1.0 and abs(linear(0.5) - 0.75) < 1e-9 and abs(linear(0.0) - 0.5) < 1e-9
    to_zero = make_schedule("lin_1e-3")  # rl-zoo3's form
    assert to_zero(1.0) == 1e-3 and abs(to_zero(0.25) - 2.5e-4) < 1e-12 and to_zero(0.0) == 0.0
    fast = make_schedule("lin_1.0_0.5_0.5")
    assert abs(fast(0.5) - 0.5) < 1e-9 and fast(0.1) == 0.5
    exp = make_schedule("exp_1.0_0.25")
    assert abs(exp(0.5) - 0.5) < 1e-9 and abs(exp(0.0) - 0.25) < 1e-9
    assert ExponentialSchedule(2.0, 1.0, 0.5)(0.0) == 1.0
    with pytest.raises(ValueError, match="Cannot read"):
        make_schedule("cosine_1_0")


# -- the estimators of Tilbury et al. (2023) ------------------------------------------------------
ALL_ESTIMATORS = ["soft", "straight_through", "gumbel_rao", "gapped_straight_through"]
ONE_HOT_ESTIMATORS = ["straight_through", "gumbel_rao", "gapped_straight_through"]


@pytest.mark.parametrize("estimator", ALL_ESTIMATORS)
def test_every_estimator_gives_a_distribution_and_a_gradient(estimator):
    th.manual_seed(0)
    logits = th.randn(8, 5, requires_grad=True)
    sample = sample_gumbel_softmax(logits, temperature=0.7, estimator=estimator)
    assert sample.shape == (8, 5) and th.allclose(sample.sum(-1), th.ones(8))
    (sample * th.arange(5.0)).sum().backward()
    assert th.isfinite(logits.grad).all() and logits.grad.abs().sum() > 0


@pytest.mark.parametrize("estimator", ONE_HOT_ESTIMATORS)
def test_one_hot_estimators_sample_the_policy(estimator):
    th.manual_seed(0)
    logits = th.log(th.tensor([0.6, 0.3, 0.1])).expand(20000, 3).clone().requires_grad_(True)
    sample = sample_gumbel_softmax(logits, 1.0, estimator)
    assert set(sample.detach().unique().tolist()) <= {0.0, 1.0}
    assert th.allclose(sample.detach().mean(0), th.tensor([0.6, 0.3, 0.1]), atol=0.02)


@pytest.mark.parametrize("estimator", ALL_ESTIMATORS)
def test_masked_actions_are_never_chosen_and_give_no_nan(estimator):
    from sb3_maddpg.common.gumbel import MASKED_LOGIT

    th.manual_seed(0)
    raw = th.randn(500, 4, requires_grad=True)
    logits = raw.masked_fill(th.tensor([False, False, True, True]), MASKED_LOGIT)
    sample = sample_gumbel_softmax(logits, 0.5, estimator)
    assert sample[:, 2:].abs().max() < 1e-6
    sample[:, 0].sum().backward()
    assert th.isfinite(raw.grad).all() and raw.grad[:, 2:].abs().max() == 0


def test_target_actions_skip_the_surrogate():
    with th.no_grad():
        sample = sample_gumbel_softmax(th.randn(6, 4), 1.0, "gumbel_rao", n_samples=1000)
    assert set(sample.unique().tolist()) <= {0.0, 1.0}


def test_gumbel_rao_noise_keeps_the_sampled_action_ahead():
    from sb3_maddpg.common.gumbel import _gumbel_rao_surrogate

    th.manual_seed(0)
    logits = 3 * th.randn(200, 6)
    hard = th.nn.functional.one_hot(sample_categorical(logits), 6).float()
    # At a vanishing temperature every conditional draw's softmax is the sampled action itself.
    surrogate = _gumbel_rao_surrogate(logits, hard, temperature=1e-4, n_samples=8)
    assert th.allclose(surrogate, hard, atol=1e-4)


def test_gapped_perturbation_keeps_the_sampled_action_ahead_by_the_gap():
    from sb3_maddpg.common.gumbel import _gapped_surrogate

    th.manual_seed(0)
    logits = th.randn(100, 5)
    hard = th.nn.functional.one_hot(sample_categorical(logits), 5).float()
    surrogate = _gapped_surrogate(logits, hard, temperature=1.0, gap=1.0)
    assert th.equal(surrogate.argmax(-1), hard.argmax(-1))
    log_ratio = th.log(surrogate.max(-1).values) - th.log((surrogate * (1 - hard)).max(-1).values)
    assert (log_ratio >= 1.0 - 1e-4).all()  # the margin in logits, at temperature 1


def test_gumbel_rao_lowers_the_variance_of_the_straight_through_gradient():
    """Rao-Blackwellisation (Paulus et al., 2021): the straight-through gradient in expectation, less variance."""
    weights = th.tensor([1.0, -2.0, 0.5, 3.0])

    def gradients(estimator: str, **options) -> th.Tensor:
        th.manual_seed(0)
        logits = th.tensor([0.2, -0.4, 0.1, 0.3]).expand(4000, 4).clone().requires_grad_(True)
        (sample_gumbel_softmax(logits, 1.0, estimator, **options) @ weights).sum().backward()
        return logits.grad

    assert gradients("gumbel_rao", n_samples=32).var(0).sum() < 0.5 * gradients("straight_through").var(0).sum()


def test_estimator_options_are_checked():
    from sb3_maddpg.common.gumbel import check_estimator

    check_estimator("gumbel_rao", {"n_samples": 4})
    with pytest.raises(ValueError, match="takes no option"):
        check_estimator("straight_through", {"gap": 1.0})
    with pytest.raises(ValueError, match="n_samples must be at least 1"):
        check_estimator("gumbel_rao", {"n_samples": 0})
    from conftest import SPREAD

    from sb3_maddpg import MADDPG

    with pytest.raises(ValueError, match="gumbel_estimator_kwargs.*takes no option"):
        MADDPG("MlpPolicy", SPREAD, gumbel_estimator="soft", gumbel_estimator_kwargs={"n_samples": 3})


def test_tags_exponential_annealing_values():
    # TAGS (temperature-annealed straight-through): geometric decay from 1.0 to 0.5 over the first half.
    tags = make_schedule("exp_1.0_0.5_0.5")
    assert tags(1.0) == 1.0 and abs(tags(0.75) - 0.5**0.5) < 1e-9 and tags(0.5) == 0.5 and tags(0.0) == 0.5


@pytest.mark.parametrize("estimator", ["gumbel_rao", "gapped_straight_through"])
def test_maddpg_anneals_logs_and_saves_the_new_estimators(tmp_path, estimator):
    import gymnasium as gym
    from conftest import SPEAKER_LISTENER
    from stable_baselines3.common.logger import configure

    from sb3_maddpg import MADDPG

    options = {"n_samples": 4} if estimator == "gumbel_rao" else {"gap": 0.5}
    env = gym.make(SPEAKER_LISTENER, continuous_actions=False)
    model = MADDPG(
        "MlpPolicy",
        env,
        gumbel_estimator=estimator,
        gumbel_estimator_kwargs=options,
        gumbel_temperature="exp_1.0_0.5",
        learning_starts=50,
        batch_size=32,
        buffer_size=1000,
        seed=0,
    )
    model.set_logger(configure(None, []))
    model.learn(200, reset_num_timesteps=False)
    assert model.temperature == pytest.approx(0.5, abs=0.01)
    assert model.logger.name_to_value["train/temperature"] == pytest.approx(model.temperature, abs=0.01)
    model.save(tmp_path / "m")
    loaded = MADDPG.load(tmp_path / "m")
    assert loaded.gumbel_estimator == estimator and loaded.gumbel_estimator_kwargs == options


def test_a_learning_rate_string_is_a_schedule_that_reaches_the_optimizers(tmp_path):
    from conftest import SPREAD

    from sb3_maddpg import MADDPG

    model = MADDPG("MlpPolicy", SPREAD, learning_rate="lin_1e-2_1e-3", learning_starts=50, batch_size=16, seed=0)
    assert model.lr_schedule(1.0) == pytest.approx(1e-2) and model.lr_schedule(0.0) == pytest.approx(1e-3)
    model.learn(200)
    lr = model.actor.optimizer.param_groups[0]["lr"]
    assert lr == pytest.approx(1e-3, rel=0.2)  # the end of training: 1e-2 decayed to 1e-3
    model.save(tmp_path / "model.zip")
    assert MADDPG.load(tmp_path / "model.zip").lr_schedule(0.0) == pytest.approx(1e-3)
    with pytest.raises(ValueError, match="Cannot read the schedule"):
        MADDPG("MlpPolicy", SPREAD, learning_rate="fast")
