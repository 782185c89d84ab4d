import pytest
import torch as th
from torch import nn

from sb3_maddpg.common.batched import BatchedLinear, BatchedMLP, BranchedCritic, clip_grad_norm_per_member


def test_batched_linear_equals_separate_linears():
    layer = BatchedLinear(3, 4, 5)
    x = th.randn(3, 7, 4)
    out = layer(x)
    for i in range(3):
        expected = x[i] @ layer.weight[i] + layer.bias[i]
        assert th.allclose(out[i], expected, atol=1e-6)


def test_members_are_independent():
    mlp = BatchedMLP(4, 6, [8, 8], 2)
    x = th.randn(4, 5, 6, requires_grad=True)
    mlp(x)[1].sum().backward()
    # Only member 1's input and weights receive gradient.
    assert x.grad[1].abs().sum() > 0
    assert x.grad[[0, 2, 3]].abs().sum() == 0
    first = mlp[0].weight.grad
    assert first[1].abs().sum() > 0 and first[[0, 2, 3]].abs().sum() == 0


def test_in_place_relu_changes_neither_outputs_nor_gradients():
    mlp = BatchedMLP(2, 3, [8, 8], 2)
    relus = [module for module in mlp if isinstance(module, nn.ReLU)]
    assert relus and all(relu.inplace for relu in relus)
    x = th.randn(2, 5, 3)
    results = []
    for inplace in (True, False):
        for relu in relus:
            relu.inplace = inplace
        mlp.zero_grad()
        out = mlp(x)
        out.pow(2).sum().backward()
        results.append([out.detach(), *(p.grad.clone() for p in mlp.parameters())])
    assert all(th.equal(a, b) for a, b in zip(*results, strict=True))
    assert not hasattr(BatchedMLP(2, 3, [8], 2, nn.Tanh)[1], "inplace")  # only ReLUs are made in place
    assert not BatchedMLP(2, 3, [8], 2, lambda: nn.ReLU())[1].inplace  # a factory is called as it is


def test_initialisation_scale_matches_nn_linear():
    layer = BatchedLinear(2, 64, 64)
    reference = nn.Linear(64, 64)
    assert abs(layer.weight.std().item() - reference.weight.std().item()) < 0.01


def test_clip_grad_norm_per_member_clips_each_member_alone():
    mlp = BatchedMLP(2, 3, [4], 1)
    x = th.randn(2, 10, 3)
    scale = th.tensor([1000.0, 1e-3]).view(2, 1, 1)
    (mlp(x) * scale).sum().backward()
    norms_before = clip_grad_norm_per_member(mlp.parameters(), max_norm=0.5)
    after = th.stack([p.grad.pow(2).flatten(1).sum(1) for p in mlp.parameters()]).sum(0).sqrt()
    assert norms_before[0] > 0.5 and abs(after[0].item() - 0.5) < 1e-3
    # The small member is left alone.
    assert th.isclose(after[1], norms_before[1])


def test_branched_critic_shapes():
    critic = BranchedCritic(3, obs_features=10, act_features=4, branch_size=16, hidden_sizes=[8])
    assert critic(th.randn(3, 5, 14)).shape == (3, 5, 1)


def test_forward_split_is_the_mlp_on_the_concatenation():
    """The first layer from its two blocks of rows equals the layer on the concatenated input (to float
    rounding: the sum is accumulated in two matmuls instead of one)."""
    th.manual_seed(0)
    mlp = BatchedMLP(4, 7 + 3, [16, 16], 1)
    head, tail = th.randn(4, 9, 7), th.randn(4, 9, 3)
    th.testing.assert_close(mlp.forward_split(head, tail), mlp(th.cat([head, tail], dim=-1)), rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("changes_per_member", [1, 3])
def test_the_own_slot_pass_is_the_plain_forward_at_the_changed_input(changes_per_member):
    """``forward_frozen_with_input_change`` (the actor update's own-slot pass) equals the plain forward on
    the input with the change added to its columns, in value and in the gradient to the change, to float
    rounding (``x W + d W_columns`` instead of ``(x + d) W``), reads only the first members, and leaves
    every weight without a gradient."""
    th.manual_seed(0)
    members, batch, head_dim, tail_dim, width = 2, 5, 6, 8, 4
    mlp = BatchedMLP(members + 1, head_dim + tail_dim, [16, 16], 1)
    head, tail = th.randn(members, batch, head_dim), th.randn(members, batch, tail_dim)
    n_changes = members * changes_per_member
    change = th.randn(n_changes, batch, width, requires_grad=True)
    slots = th.randint(0, tail_dim - width + 1, (n_changes, 1))
    columns = head_dim + slots + th.arange(width)  # (n_changes, width)
    fast = mlp.forward_frozen_with_input_change(head, tail, change, columns)
    assert fast.shape == (members, changes_per_member * batch, 1)
    (fast_grad,) = th.autograd.grad(fast.sum(), change)
    inputs = th.cat([head, tail], dim=-1).repeat_interleave(changes_per_member, dim=0)
    moved = inputs.scatter_add(-1, columns[:, None, :].expand(-1, batch, -1), change)
    per_member = moved.reshape(members, changes_per_member * batch, -1)  # change m * R + r: rows r * B + b
    unread = th.zeros(1, *per_member.shape[1:])
    plain = mlp(th.cat([per_member, unread]))[:members]
    (plain_grad,) = th.autograd.grad(plain.sum(), change)
    th.testing.assert_close(fast, plain, rtol=1e-5, atol=1e-6)
    th.testing.assert_close(fast_grad, plain_grad, rtol=1e-5, atol=1e-6)
    assert all(p.grad is None for p in mlp.parameters())
    with th.no_grad():  # the last member is not read: NaN there changes nothing
        for layer in list(mlp)[::2]:
            layer.weight[members:] = float("nan")
    th.testing.assert_close(mlp.forward_frozen_with_input_change(head, tail, change, columns), fast, rtol=0, atol=0)
