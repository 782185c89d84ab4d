"""MADDPG's training logs: each agent's losses, the temperature, the inferred-policy fit."""

from __future__ import annotations

import torch as th

from sb3_maddpg.common.off_policy_algorithm import MultiAgentOffPolicyAlgorithm


class LossRecording(MultiAgentOffPolicyAlgorithm):
    """The ``train/`` records of :class:`~sb3_maddpg.MADDPG`'s update (a base class of it, not an algorithm)."""

    def _record_losses(self, critic_losses: th.Tensor, actor_losses: th.Tensor | None) -> None:
        """Per-agent losses (a critic loss is the mean over the agent's critics); no actor loss when
        ``policy_delay`` skipped every actor update of this call."""
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self._record_per_agent("train/critic_loss", critic_losses.mean(), critic_losses)
        if actor_losses is not None:
            self._record_per_agent("train/actor_loss", actor_losses.mean(), actor_losses)
        if not self.policy.gaussian_exploration:
            self.logger.record("train/temperature", self.temperature)

    def _record_inference(self, losses: th.Tensor, errors: th.Tensor) -> None:
        """The inferred-policy fit: its loss, and its distance to the true policies, per observing agent."""
        error_name = "inference_kl" if self.agent_spec.discrete else "inference_action_error"
        self.logger.record("train/inference_loss", losses.mean().item())
        per_observer = errors.view(self.agent_spec.n_agents, -1).mean(dim=1)  # pairs are observer-major
        self._record_per_agent(f"train/{error_name}", errors.mean(), per_observer)
