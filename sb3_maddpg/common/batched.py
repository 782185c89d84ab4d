"""Networks batched over agents: one module holds every agent's network.

Each layer stores its weights as ``(n_members, in, out)`` and runs one ``baddbmm`` for all
members, so a forward or backward pass serves every agent at once instead of a Python loop
over agents. A member is an agent (or, with policy ensembles, an agent's sub-policy). Adam is
elementwise, so one optimizer over the batched parameters keeps each member's state
separate; gradient-norm clipping is done per member by :func:`clip_grad_norm_per_member`.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterable, Sequence

import torch as th
from torch import nn


class BatchedLinear(nn.Module):
    """``n_members`` independent linear layers evaluated in one batched matmul.

    :param n_members: number of independent layers
    :param in_features: input size of each layer
    :param out_features: output size of each layer
    """

    def __init__(self, n_members: int, in_features: int, out_features: int) -> None:
        super().__init__()
        self.n_members, self.in_features, self.out_features = n_members, in_features, out_features
        self.weight = nn.Parameter(th.empty(n_members, in_features, out_features))
        self.bias = nn.Parameter(th.empty(n_members, 1, out_features))
        self.reset_parameters()

    def reset_parameters(self) -> None:
        # nn.Linear's initialisation (kaiming_uniform with a=sqrt(5) is U(-1/sqrt(fan_in), 1/sqrt(fan_in))),
        # written out because init.kaiming_uniform_ would read the member axis as part of the fan-in.
        bound = 1.0 / math.sqrt(self.in_features) if self.in_features > 0 else 0.0
        nn.init.uniform_(self.weight, -bound, bound)
        nn.init.uniform_(self.bias, -bound, bound)

    def forward(self, x: th.Tensor) -> th.Tensor:
        """:param x: ``(n_members, batch, in_features)``
        :return: ``(n_members, batch, out_features)``"""
        return th.baddbmm(self.bias, x, self.weight)

    def extra_repr(self) -> str:
        return f"n_members={self.n_members}, in_features={self.in_features}, out_features={self.out_features}"


def _activation(activation_fn: type[nn.Module]) -> nn.Module:
    # A ReLU overwrites its input in place: the pre-activation is a fresh (members, batch, width) tensor that
    # nothing else reads, and allocating and writing another one costs more than the ReLU's arithmetic.
    is_relu = isinstance(activation_fn, type) and issubclass(activation_fn, nn.ReLU)
    return activation_fn(inplace=True) if is_relu else activation_fn()


class BatchedMLP(nn.Sequential):
    """An MLP per member, all members evaluated together.

    :param n_members: number of independent networks
    :param in_features: input size
    :param hidden_sizes: sizes of the hidden layers
    :param out_features: output size (no activation on the output)
    :param activation_fn: activation class between layers
    """

    def __init__(
        self,
        n_members: int,
        in_features: int,
        hidden_sizes: Sequence[int],
        out_features: int,
        activation_fn: type[nn.Module] = nn.ReLU,
    ) -> None:
        layers: list[nn.Module] = []
        sizes = [in_features, *hidden_sizes]
        for size_in, size_out in itertools.pairwise(sizes):
            layers += [BatchedLinear(n_members, size_in, size_out), _activation(activation_fn)]
        layers.append(BatchedLinear(n_members, sizes[-1], out_features))
        super().__init__(*layers)
        self.n_members = n_members

    def forward_frozen(self, x: th.Tensor) -> th.Tensor:
        """``self(x)`` with the weights detached: differentiable in ``x`` only, no weight records a gradient."""
        return _frozen(self, x)

    def forward_split(self, head: th.Tensor, tail: th.Tensor) -> th.Tensor:
        """``self(th.cat([head, tail], dim=-1))`` without building that concatenation.

        A centralised critic's ``head`` (every agent's observations) is the same for all N critics:
        concatenating it with each critic's actions would copy it N times.

        :param head: ``(n_members, batch, d)``, the first ``d`` input columns
        :param tail: ``(n_members, batch, in_features - d)``, the others
        :return: ``(n_members, batch, out_features)``
        """
        first = self[0]
        return self._after_first(_split_first_layer(head, tail, first.weight, first.bias))

    def forward_frozen_with_input_change(
        self, head: th.Tensor, tail: th.Tensor, change: th.Tensor, change_columns: th.Tensor
    ) -> th.Tensor:
        """The first ``M`` members at ``[head, tail]`` with ``change`` added to a few input columns,
        differentiable in ``change`` only: no weight records a gradient.

        The pre-activation at ``[head, tail]`` is computed without gradient; the change enters as
        ``change @ W[columns]``. The backward pass then reads only those columns' rows of the first
        layer instead of the whole input, and skips every weight gradient. Each member may take ``R``
        changes of its one base input (``R`` results per member).

        :param head: ``(M, batch, d)``, the first input columns of the first ``M`` members
        :param tail: ``(M, batch, in_features - d)``, the other input columns
        :param change: ``(M * R, batch, C)``, change ``r`` of member ``m`` at ``m * R + r``
        :param change_columns: ``(M * R, C)``, the input columns each change is added to
        :return: ``(M, R * batch, out_features)``
        """
        members = head.shape[0]
        first = self[0]
        weight, bias = first.weight.detach()[:members], first.bias.detach()[:members]
        with th.no_grad():
            hidden = _split_first_layer(head, tail, weight, bias)
        per_member = change.shape[0] // members
        member_of_change = th.arange(members, device=change.device).repeat_interleave(per_member)
        moved = th.bmm(change, weight[member_of_change[:, None], change_columns])  # (M * R, batch, H)
        if per_member == 1:
            hidden = hidden + moved
        else:  # each member's one base row set, moved by each of its R changes
            hidden = (hidden.unsqueeze(1) + moved.view(members, per_member, *moved.shape[1:])).flatten(1, 2)
        return self._after_first(hidden, frozen_members=members)

    def _after_first(self, hidden: th.Tensor, frozen_members: int | None = None) -> th.Tensor:
        """The layers after the first, on the first layer's pre-activation.

        :param frozen_members: use the first ``frozen_members`` members' weights without recording their
            gradients (``hidden`` holds only their rows); ``None``: every member, as ``forward``
        """
        layers: list[Callable[[th.Tensor], th.Tensor]] = list(self)[1:]
        for module in layers:
            if isinstance(module, BatchedLinear) and frozen_members is not None:
                weight, bias = module.weight.detach()[:frozen_members], module.bias.detach()[:frozen_members]
                hidden = th.baddbmm(bias, hidden, weight)
            else:
                hidden = module(hidden)
        return hidden


def _frozen(layers: nn.Sequential, x: th.Tensor) -> th.Tensor:
    """``layers(x)``, each :class:`BatchedLinear` with its weights detached."""
    for module in layers:
        if isinstance(module, BatchedLinear):
            x = th.baddbmm(module.bias.detach(), x, module.weight.detach())
        else:
            x = module(x)
    return x


def _split_first_layer(head: th.Tensor, tail: th.Tensor, weight: th.Tensor, bias: th.Tensor) -> th.Tensor:
    """A first layer on ``[head, tail]`` from its two blocks of rows."""
    head_dim = head.shape[-1]
    hidden = th.baddbmm(bias, head, weight[:, :head_dim])
    return hidden.baddbmm_(tail, weight[:, head_dim:])  # in place: no copy of the (members, batch, H) sum


class BranchedCritic(nn.Module):
    """A critic with separate state and action branches, concatenated before the head.

    The rover paper's critic: ``tanh(W_s s)`` and ``tanh(W_a a)`` (``branch_size`` each),
    concatenated, then ``hidden_sizes`` and a scalar output.

    :param n_members: number of independent critics
    :param obs_features: size of the state part of the critic input (the first columns)
    :param act_features: size of the action part (the remaining columns)
    :param branch_size: width of each branch
    :param hidden_sizes: hidden layers after the concatenation
    :param activation_fn: activation class
    """

    def __init__(
        self,
        n_members: int,
        obs_features: int,
        act_features: int,
        branch_size: int = 512,
        hidden_sizes: Sequence[int] = (),
        activation_fn: type[nn.Module] = nn.Tanh,
    ) -> None:
        super().__init__()
        self.obs_features = obs_features
        self.obs_branch = nn.Sequential(BatchedLinear(n_members, obs_features, branch_size), activation_fn())
        self.act_branch = nn.Sequential(BatchedLinear(n_members, act_features, branch_size), activation_fn())
        self.head = BatchedMLP(n_members, 2 * branch_size, hidden_sizes, 1, activation_fn)
        self.n_members = n_members

    def forward(self, x: th.Tensor) -> th.Tensor:
        obs, act = x[..., : self.obs_features], x[..., self.obs_features :]
        return self.head(th.cat([self.obs_branch(obs), self.act_branch(act)], dim=-1))

    def forward_frozen(self, x: th.Tensor) -> th.Tensor:
        """``self(x)`` with the weights detached: differentiable in ``x`` only, no weight records a gradient."""
        obs, act = x[..., : self.obs_features], x[..., self.obs_features :]
        return _frozen(self.head, th.cat([_frozen(self.obs_branch, obs), _frozen(self.act_branch, act)], dim=-1))


def clip_grad_norm_per_member(parameters: Iterable[nn.Parameter], max_norm: float) -> th.Tensor:
    """Clip the gradient norm of each member separately (the paper clips each agent's gradient).

    Every parameter must carry the member axis first. Returns the norms before clipping.

    :param parameters: batched parameters with gradients
    :param max_norm: the largest gradient norm each member keeps
    """
    grads = [p.grad for p in parameters if p.grad is not None]
    norms = th.linalg.vector_norm(th.stack([th.linalg.vector_norm(g.flatten(1), dim=1) for g in grads]), dim=0)
    scale = (max_norm / (norms + 1e-6)).clamp(max=1.0)
    for g in grads:
        g.mul_(scale.view(-1, *([1] * (g.dim() - 1))))
    return norms
