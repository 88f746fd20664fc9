"""n-step returns for the student's stored transitions, hindsight copies included.

With sparse rewards a success reaches the start of a 90-step attempt only after about 90 TD(0)
bootstraps. An n-step transition carries it n steps at once: from ``(s_t, a_t)`` it holds

- ``next.reward``: ``r_t + gamma r_{t+1} + ... + gamma^(m-1) r_{t+m-1}``,
- ``next.state`` / ``next.occupancy``: the state after step ``t + m - 1``,
- ``steps_to_next_obs``: ``m``; TorchRL's TD(0) target then bootstraps with ``gamma^m``
  (the key its ``MultiStep`` transform writes, which ``TD0Estimator`` reads),

with ``m = n``, or fewer where the attempt ends first: on its first terminal step (a success;
``next.terminated``, no bootstrap) or at its last step (``next.truncated`` as the attempt's last
transition had it). The actions after step t are the behaviour's, not the current policy's:
uncorrected n-step returns, as in Rainbow (Hessel et al., 2018) and D4PG.

A hindsight copy of step t towards goal g (:class:`amtc.learning.hindsight.HindsightRelabeller`)
gets the returns of the same attempt under g's rewards: ``success_reward`` on the first step
whose next position lies within ``success_radius`` of g (terminal), ``failure_reward`` on every
step before it. Its next state and goal channel show g.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict

from amtc.envs.rules import reached_all
from amtc.learning.hindsight import GOAL, GOAL_CHANNEL

STEPS = "steps_to_next_obs"
"""The key of a transition's number of steps m to its next state, int64 [1]; TorchRL's value
estimators discount the bootstrapped value by ``gamma^m`` when a batch carries it."""


class NStep:
    """``attempt(transitions)`` and ``copies(attempt, copies)``: the n-step form of an attempt as
    played and of its hindsight copies (in the order ``HindsightRelabeller.relabel`` gives them,
    the k copies of step 0 first)."""

    def __init__(self, n: int, gamma: float, success_radius: float, success_reward: float, failure_reward: float):
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ValueError(f"n must be an int >= 1, got {n!r}")
        self.n, self.gamma = n, float(gamma)
        self.success_radius = float(success_radius)
        self.success_reward, self.failure_reward = float(success_reward), float(failure_reward)

    def attempt(self, transitions: TensorDict) -> TensorDict:
        """``transitions`` [L] (time order), each step made an n-step transition."""
        length = transitions.shape[0]
        steps = torch.arange(length)
        index, valid = self._window(steps, length)
        rewards = transitions["next", "reward"].reshape(-1)[index]
        terminal = transitions["next", "terminated"].reshape(-1)[index] & valid
        return self._combine(transitions, transitions.clone(), steps, rewards, terminal, valid, goals=None)

    def copies(self, attempt: TensorDict, copies: TensorDict) -> TensorDict:
        """The n-step form of ``copies``, the hindsight copies of ``attempt`` [L]."""
        length = attempt.shape[0]
        if length == 0 or copies.shape[0] % length:
            raise ValueError(f"expected k copies of each of the attempt's {length} steps, got {copies.shape[0]}")
        steps = torch.arange(length).repeat_interleave(copies.shape[0] // length)
        index, valid = self._window(steps, length)
        goals = copies["state"][:, GOAL]
        positions = attempt["next", "state"][:, :2][index]
        reached = reached_all(positions.numpy(), goals.numpy()[:, None, :], self.success_radius)
        terminal = torch.from_numpy(reached) & valid
        rewards = torch.where(terminal, self.success_reward, self.failure_reward)
        return self._combine(attempt, copies, steps, rewards, terminal, valid, goals=goals)

    def _window(self, steps: torch.Tensor, length: int) -> tuple[torch.Tensor, torch.Tensor]:
        """(index, valid) [C, n]: the attempt's steps ``t .. t + n - 1`` from each of ``steps``
        (clamped to its last step) and whether each lies inside the attempt."""
        window = steps[:, None] + torch.arange(self.n)[None, :]
        return window.clamp(max=length - 1), window < length

    def _combine(self, attempt: TensorDict, out: TensorDict, steps: torch.Tensor, rewards: torch.Tensor,
                 terminal: torch.Tensor, valid: torch.Tensor, goals: torch.Tensor | None) -> TensorDict:
        """``out`` [C] (transitions starting at ``steps`` of ``attempt``) with the n-step reward,
        next state and flags, from each window's rewards, terminal flags and validity [C, n]."""
        length = attempt.shape[0]
        before_terminal = torch.cumsum(terminal.long(), 1) - terminal.long() == 0
        used = valid & before_terminal
        m = used.sum(1)
        powers = self.gamma ** torch.arange(self.n, dtype=torch.float64)
        reward = (rewards.double() * powers * used).sum(1)
        last = steps + m - 1
        terminated = (terminal & used).any(1)
        truncated = ~terminated & (last == length - 1) & attempt["next", "truncated"].reshape(-1)[-1]
        next_state = attempt["next", "state"][last].clone()
        next_maps = attempt["next", "occupancy"][last].clone()
        if goals is not None:
            next_state[:, GOAL] = goals
            next_maps[:, GOAL_CHANNEL] = out["next", "occupancy"][:, GOAL_CHANNEL]
        out["next", "state"] = next_state
        out["next", "occupancy"] = next_maps
        out["next", "reward"] = reward.to(torch.float32).unsqueeze(-1)
        out["next", "terminated"] = terminated.unsqueeze(-1)
        out["next", "truncated"] = truncated.unsqueeze(-1)
        out["next", "done"] = (terminated | truncated).unsqueeze(-1)
        out[STEPS] = m.unsqueeze(-1)
        return out
