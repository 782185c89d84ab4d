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
