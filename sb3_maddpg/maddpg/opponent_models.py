"""Inferring the other agents' policies (Lowe et al., 2017, section 4.2).

Agent ``i`` fits an approximation ``mu_hat_i^j(a_j | o_j)`` of every other agent ``j``'s policy
from ``j``'s observed actions, by maximising ``log mu_hat_i^j(a_j | o_j) + lambda * H(mu_hat_i^j)``,
and its critic's target uses ``mu_hat_i^j`` in place of ``j``'s target policy. The ``N * (N - 1)``
approximations form one batched network (one member per ``(i, j)`` pair, ``i != j``):

- discrete actions: a categorical over ``j``'s actions (the member outputs its logits);
- continuous actions: a diagonal Gaussian with a learned mean (``tanh``, in the [-1, 1] action
  scale of the replay buffer) and a learned, state-dependent log-std.

:class:`InferredPolicies` is that network; the functions below it take the members' outputs and
the pairs' action masks, so they know nothing of the networks.
"""

from __future__ import annotations

import math

import torch as th
import torch.nn.functional as F
from torch import nn

from sb3_maddpg.common.batched import BatchedMLP
from sb3_maddpg.common.finished_agents import masked_mean
from sb3_maddpg.common.gumbel import MASKED_LOGIT, sample_gumbel_softmax
from sb3_maddpg.common.policies import load_layers_saved_unnested

#: The Gaussian's log-std is clamped to this range (SAC's bounds): no collapse, no explosion.
LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0
_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


def agent_pairs(n_agents: int) -> tuple[th.Tensor, th.Tensor]:
    """The ``(observer i, other j)`` pairs with ``i != j``, observer-major: ``(0,1), (0,2), (1,0), ...``."""
    observers, others = zip(*[(i, j) for i in range(n_agents) for j in range(n_agents) if i != j], strict=True)
    return th.tensor(observers), th.tensor(others)


class InferredPolicies(nn.Module):
    """Every agent's approximations ``mu_hat_i^j`` of the other agents' policies: one member per pair.

    :param act_mask: ``(N, A)`` bool, each agent's real action dims
    :param feature_dim: F, the input size (the approximated agent's features ``o_j``)
    :param discrete: categorical approximations (else Gaussian)
    :param net_arch: hidden sizes
    :param activation_fn: activation between hidden layers
    """

    def __init__(
        self,
        act_mask: th.Tensor,
        feature_dim: int,
        discrete: bool,
        net_arch: list[int],
        activation_fn: type[nn.Module] = nn.ReLU,
    ) -> None:
        super().__init__()
        n_agents, act_dim = act_mask.shape
        self.n_agents, self.discrete = n_agents, discrete
        observers, others = agent_pairs(n_agents)
        self.register_buffer("pair_observers", observers, persistent=False)
        self.register_buffer("pair_others", others, persistent=False)
        self.register_buffer("pair_mask", act_mask[others][:, None], persistent=False)
        self.net = BatchedMLP(len(observers), feature_dim, net_arch, output_dim(act_dim, discrete), activation_fn)
        load_layers_saved_unnested(self, "net")

    def forward(self, features: th.Tensor) -> th.Tensor:
        """Pair ``(i, j)``'s model of agent ``j``'s policy, evaluated on ``o_j``.

        :param features: ``(B, N, F)``
        :return: ``(P, B, D)``, ``P = N * (N - 1)`` pairs, observer-major
        """
        return self.net(features.transpose(0, 1)[self.pair_others])

    def log_prob_and_entropy(self, outputs: th.Tensor, actions: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """``(P, B)`` log-likelihood of agent ``j``'s buffer actions under pair ``(i, j)``'s model, and its entropy.

        :param outputs: from :meth:`forward`
        :param actions: ``(B, N, A)`` the buffer's actions in the critic's encoding
        """
        return log_prob_and_entropy(outputs, actions.transpose(0, 1)[self.pair_others], self.pair_mask, self.discrete)

    def fit_loss(
        self, features: th.Tensor, actions: th.Tensor, alive: th.Tensor | None, entropy_weight: float
    ) -> tuple[th.Tensor, th.Tensor]:
        """The fit's loss, each pair's ``-E[log mu_hat_i^j(a_j | o_j) + lambda H(mu_hat_i^j)]`` over the
        rows where agent ``j`` acted, and the members' outputs it was computed from.

        :param features: ``(B, N, F)``
        :param actions: ``(B, N, A)``, the buffer's actions in the critics' encoding
        :param alive: ``(B, N)`` (agents that finish early: a finished agent's rows are not its actions), or ``None``
        :param entropy_weight: ``lambda``
        :return: ``(N * (N - 1),)`` and ``(N * (N - 1), B, output_dim)``
        """
        outputs = self(features)
        log_prob, entropy = self.log_prob_and_entropy(outputs, actions)
        pair_weights = None if alive is None else alive.T[self.pair_others]
        return -masked_mean(log_prob + entropy_weight * entropy, pair_weights), outputs

    def joint_actions(
        self, features: th.Tensor, actions: th.Tensor, temperature: float, estimator: str, **options: float
    ) -> th.Tensor:
        """Each critic's joint action with its models of the other agents: ``(N, B, N, A)``.

        Critic ``i`` keeps ``actions[:, i]`` (its own agent's action) and sees, for every other
        agent ``j``, the action of its model ``mu_hat_i^j(o_j)``.

        :param features: ``(B, N, F)``
        :param actions: ``(B, N, A)`` the agents' own actions (their target policies')
        """
        modelled = approximate_actions(self(features), self.pair_mask, self.discrete, temperature, estimator, **options)
        joint = actions.unsqueeze(0).repeat(self.n_agents, 1, 1, 1)
        joint[self.pair_observers, :, self.pair_others] = modelled
        return joint

    def error(self, outputs: th.Tensor, actor_outputs: th.Tensor) -> th.Tensor:
        """``(P,)`` distance of each model to the true policy (KL, or mean action error) on the batch.

        :param outputs: from :meth:`forward`
        :param actor_outputs: ``(N, B, A)`` the true policies' outputs on the same rows
        """
        return approximation_error(outputs, actor_outputs[self.pair_others], self.pair_mask, self.discrete)


def output_dim(act_dim: int, discrete: bool) -> int:
    """Size of one approximation's output: logits, or a mean and a log-std per action dim."""
    return act_dim if discrete else 2 * act_dim


def _gaussian(outputs: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
    mean, log_std = outputs.chunk(2, dim=-1)
    return th.tanh(mean), log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)


def log_prob_and_entropy(
    outputs: th.Tensor, actions: th.Tensor, mask: th.Tensor, discrete: bool
) -> tuple[th.Tensor, th.Tensor]:
    """Log-likelihood of the observed actions and entropy of each approximation.

    :param outputs: ``(P, B, D)`` the approximations' outputs
    :param actions: ``(P, B, A)`` the other agent's observed actions (one-hot, or [-1, 1])
    :param mask: ``(P, 1, A)`` the other agent's real action dims
    :param discrete: categorical (else Gaussian) approximations
    :return: two ``(P, B)`` tensors
    """
    if discrete:
        log_p = F.log_softmax(outputs.masked_fill(~mask, MASKED_LOGIT), dim=-1)
        return (log_p * actions).sum(dim=-1), -(log_p.exp() * log_p).sum(dim=-1)
    mean, log_std = _gaussian(outputs)
    weights = mask.to(outputs.dtype)
    z = (actions - mean) * th.exp(-log_std)
    log_prob = ((-0.5 * z.pow(2) - log_std - _HALF_LOG_2PI) * weights).sum(dim=-1)
    entropy = ((log_std + 0.5 + _HALF_LOG_2PI) * weights).sum(dim=-1)
    return log_prob, entropy


def approximate_actions(
    outputs: th.Tensor, mask: th.Tensor, discrete: bool, temperature: float, estimator: str, **options: float
) -> th.Tensor:
    """The actions the critic target uses for the other agents: a Gumbel-softmax sample of the
    categorical (the same estimator as the policies'), or the Gaussian's mean.

    :return: ``(P, B, A)``, padded dims zero
    """
    if discrete:
        return sample_gumbel_softmax(outputs.masked_fill(~mask, MASKED_LOGIT), temperature, estimator, **options)
    return _gaussian(outputs)[0] * mask


def approximation_error(outputs: th.Tensor, true_outputs: th.Tensor, mask: th.Tensor, discrete: bool) -> th.Tensor:
    """How far each approximation is from the policy it approximates, on the batch.

    Discrete: ``KL(pi_j || mu_hat_i^j)`` in nats; continuous: the mean absolute difference
    between the Gaussian's mean and ``mu_j(o_j)`` over the real action dims.

    :param outputs: ``(P, B, D)`` the approximations' outputs
    :param true_outputs: ``(P, B, A)`` the approximated agents' actor outputs (logits, or pre-tanh)
    :param mask: ``(P, 1, A)``
    :return: ``(P,)``
    """
    if discrete:
        log_p = F.log_softmax(true_outputs.masked_fill(~mask, MASKED_LOGIT), dim=-1)
        log_q = F.log_softmax(outputs.masked_fill(~mask, MASKED_LOGIT), dim=-1)
        return (log_p.exp() * (log_p - log_q)).sum(dim=-1).mean(dim=1)
    weights = mask.to(outputs.dtype)
    error = (_gaussian(outputs)[0] - th.tanh(true_outputs)).abs() * weights
    return error.sum(dim=(1, 2)) / (weights.sum(dim=(1, 2)) * outputs.shape[1])
