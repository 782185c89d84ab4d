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
    fast = make_schedule("lin_1.0_0.5_0.5")
    assert abs(fast(0.5) - 0.5) < 1e-9 and fast(0.1) == 0.5
    exp = make_schedule("exp_1.0_0.25")
    assert abs(exp(0.5) - 0.5) < 1e-9 and abs(exp(0.0) - 0.25) < 1e-9
    assert ExponentialSchedule(2.0, 1.0, 0.5)(0.0) == 1.0
    with pytest.raises(ValueError, match="Cannot read"):
        make_schedule("cosine_1_0")
