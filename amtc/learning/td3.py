"""One group's TD3 learner: actor, exploration policy, TD3 loss, target updater and optimisers.

The group names ("teacher_0", ..., "student") live with the caller, who keeps one ``TD3Agent``
per group. ``update`` is one gradient step, TD3 as in Fujimoto et al. (2018):

- every call: a critic step on the batch (twin critics, clipped double-Q target with target
  policy smoothing, squared error);
- every ``policy_delay``-th call (the 2nd, 4th, ...): an actor step on the same batch, its loss
  ``-Q1(s, pi(s))`` plus the BC loss when the agent has one with a weight > 0, then the soft
  update of all target networks (actor and critics), as in the TD3 paper and TorchRL's TD3 example.

Randomness (the target policy noise and the exploration noise) comes from TorchRL, which draws
from the global torch RNG: the caller seeds it once per run, and saves ``torch.get_rng_state()``
with ``state_dict()`` for an exact resume.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictModuleBase, TensorDictSequential
from torchrl.data import Bounded
from torchrl.modules import AdditiveGaussianModule, OrnsteinUhlenbeckProcessModule
from torchrl.objectives import TD3Loss, ValueEstimators

from amtc.envs.worlds import WorldSpec, world_spec
from amtc.learning.bc_loss import BCLoss
from amtc.learning.fast_exploration import FastExploration
from amtc.learning.networks import LIGHT, NetworkSpec, make_action_spec, make_actor, make_critic
from amtc.learning.td3_losses import BoundTD3Losses, ClippedTD0Estimator, ForeachSoftUpdate


@dataclass(frozen=True)
class TD3Hyperparameters:
    """TD3 settings; the defaults are the paper's."""

    gamma: float = 0.99
    tau: float = 0.005
    policy_noise: float = 0.1
    noise_clip: float = 0.2
    policy_delay: int = 2
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    exploration_sigma: float = 0.1
    """Std of the Gaussian added to the actor's action while collecting, in action units."""
    exploration_correlation: float = 0.0
    """Correlation rho of the exploration noise from one turn to the next, in [0, 1). 0: i.i.d.
    noise (``AdditiveGaussianModule``, the paper's). Above 0: an Ornstein-Uhlenbeck process
    (``OrnsteinUhlenbeckProcessModule``) with that correlation per step and stationary std
    ``exploration_sigma``, restarted at 0 on each agent's first turn of a trial."""
    critic_loss: str = "l2"
    """TorchRL ``distance_loss`` name; "l2" is the TD3 paper's squared error."""
    target_range: tuple[float, float] | None = None
    """None, or ``(low, high)``: TD targets are clipped to it (:class:`ClippedTD0Estimator`)."""
    n_step: bool = False
    """The batches hold n-step transitions (:mod:`amtc.learning.n_step`), each with its number of
    steps to its next state; a batch without them is refused rather than bootstrapped with gamma."""

    def __post_init__(self):
        if not 0.0 <= self.gamma <= 1.0:
            raise ValueError(f"TD3Hyperparameters.gamma must lie in [0, 1], got {self.gamma}")
        if not 0.0 < self.tau <= 1.0:
            raise ValueError(f"TD3Hyperparameters.tau must lie in (0, 1], got {self.tau}")
        for name in ("policy_noise", "noise_clip", "exploration_sigma"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"TD3Hyperparameters.{name} must be >= 0, got {getattr(self, name)}")
        if not 0.0 <= self.exploration_correlation < 1.0:
            raise ValueError(
                f"TD3Hyperparameters.exploration_correlation must lie in [0, 1), got {self.exploration_correlation}"
            )
        for name in ("actor_lr", "critic_lr"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"TD3Hyperparameters.{name} must be > 0, got {getattr(self, name)}")
        if isinstance(self.policy_delay, bool) or not isinstance(self.policy_delay, int) or self.policy_delay < 1:
            raise ValueError(f"TD3Hyperparameters.policy_delay must be an int >= 1, got {self.policy_delay!r}")
        if self.target_range is not None and not (
            len(self.target_range) == 2 and math.isfinite(self.target_range[0])
            and math.isfinite(self.target_range[1]) and self.target_range[0] <= self.target_range[1]
        ):
            raise ValueError(f"TD3Hyperparameters.target_range must be None or finite (low, high) with low <= high, "
                             f"got {self.target_range!r}")
        if self.critic_loss not in ("l2", "l1", "smooth_l1"):
            raise ValueError(
                f"TD3Hyperparameters.critic_loss must be 'l2', 'l1' or 'smooth_l1', got {self.critic_loss!r}"
            )


def _on(batch: TensorDictBase, device: torch.device) -> TensorDictBase:
    """``batch`` on ``device``; unchanged (no copy, no TensorDict pass) when every tensor is there."""
    if batch.device == device or all(tensor.device == device for tensor in batch.values(True, True)):
        return batch
    return batch.to(device)


def make_exploration_module(hyperparameters: TD3Hyperparameters, action_spec: Bounded,
                            device: torch.device, time_step: float | None = None) -> TensorDictModuleBase:
    """TorchRL's exploration noise for one group; the noisy action is projected onto the box.

    An Ornstein-Uhlenbeck step is ``n' = n - theta n dt + sigma sqrt(dt) W`` (TorchRL's form), so
    with dt the world's step (``time_step``; None: the default world's), ``theta = (1 - rho) / dt``
    gives the correlation rho per step and ``sigma = std * sqrt(1 - rho^2) / sqrt(dt)`` the
    stationary std, whatever dt is.
    """
    dt = world_spec().time_step if time_step is None else time_step
    std, rho = float(hyperparameters.exploration_sigma), float(hyperparameters.exploration_correlation)
    if rho == 0.0:
        return AdditiveGaussianModule(
            spec=action_spec, sigma_init=std, sigma_end=std, action_key="action", device=device
        )
    return OrnsteinUhlenbeckProcessModule(
        spec=action_spec, eps_init=1.0, eps_end=1.0, annealing_num_steps=1,
        theta=(1.0 - rho) / dt, sigma=std * math.sqrt(1.0 - rho**2) / math.sqrt(dt),
        dt=dt, action_key="action", is_init_key="is_init", device=device,
    )


class TD3Agent:
    """TD3 for one group of agents, with an optional behaviour-cloning term on the actor.

    Args (keyword only):
        actor: the deterministic actor, ["state", "occupancy"] -> ["action"] inside the box.
        critic: the Q network template, ["state", "occupancy", "action"] -> ["state_action_value"];
            ``TD3Loss`` draws two fresh parameter copies from it (the twin critics).
        action_spec: the action box (``Bounded``), used for target smoothing and exploration.
        hyperparameters: ``TD3Hyperparameters``.
        bc_loss: a ``BCLoss`` over this ``actor``, or None for no behaviour cloning.
        device: where every network, optimiser state and batch lives.

    ``loss`` (TorchRL's ``TD3Loss``) owns the parameters, the target networks and the value
    estimator; the losses are computed on them by :class:`amtc.learning.td3_losses.BoundTD3Losses`
    (``bound_losses``), the same numbers as ``TD3Loss``'s own forward to the bit without its
    per-forward parameter swaps. The twin critics run one after the other: on this CPU,
    TorchRL's vmapped critics made a whole update about 1.9x slower.

    ``actor`` is the policy to evaluate with (no noise); ``exploration_policy`` adds Gaussian
    noise (i.i.d. or Ornstein-Uhlenbeck, see ``TD3Hyperparameters.exploration_correlation``) and
    clips the action to the box, as TorchRL's modules do; ``collection_policy`` is the same
    policy as collection runs it (:class:`amtc.learning.fast_exploration.FastExploration`).
    """

    def __init__(
        self,
        *,
        actor: TensorDictModule,
        critic: TensorDictModule,
        action_spec: Bounded | None = None,
        hyperparameters: TD3Hyperparameters = TD3Hyperparameters(),
        bc_loss: BCLoss | None = None,
        device: torch.device | str = "cpu",
        time_step: float | None = None,
    ):
        if bc_loss is not None and bc_loss.actor_network is not actor:
            raise ValueError("bc_loss must be built over this agent's actor")
        self.device = torch.device(device)
        self.hyperparameters = hyperparameters
        self.action_spec = (action_spec if action_spec is not None else make_action_spec()).to(self.device)
        self.actor = actor.to(self.device)
        self.bc_loss = bc_loss

        self.loss = TD3Loss(
            self.actor,
            critic.to(self.device),
            action_spec=self.action_spec,
            policy_noise=hyperparameters.policy_noise,
            noise_clip=hyperparameters.noise_clip,
            loss_function=hyperparameters.critic_loss,
            delay_actor=True,
            delay_qvalue=True,
            deactivate_vmap=True,
        )
        if hyperparameters.target_range is None and not hyperparameters.n_step:
            self.loss.make_value_estimator(ValueEstimators.TD0, gamma=hyperparameters.gamma)
        else:
            low, high = hyperparameters.target_range or (-math.inf, math.inf)
            estimator = ClippedTD0Estimator(low=low, high=high, n_step=hyperparameters.n_step,
                                            gamma=hyperparameters.gamma, value_network=None, device=self.device)
            keys = self.loss.tensor_keys
            estimator.set_keys(value=keys.state_action_value, reward=keys.reward, done=keys.done,
                               terminated=keys.terminated)
            self.loss.make_value_estimator(estimator)
        self.target_updater = ForeachSoftUpdate(self.loss, tau=hyperparameters.tau)
        self.bound_losses = BoundTD3Losses(self.loss, bc_loss)

        self.exploration_module = make_exploration_module(hyperparameters, self.action_spec, self.device, time_step)
        self.exploration_policy = TensorDictSequential(self.actor, self.exploration_module)
        self.collection_policy = FastExploration(self.actor, self.exploration_module, self.action_spec)

        # foreach: one kernel call per step for all parameters, the same numbers as the loop.
        self.actor_optimizer = torch.optim.Adam(self.actor.parameters(), lr=hyperparameters.actor_lr, foreach=True)
        critic_params = [p for p in self.loss.qvalue_network_params.values(True, True) if p.requires_grad]
        self.critic_optimizer = torch.optim.Adam(critic_params, lr=hyperparameters.critic_lr, foreach=True)
        self.num_updates = 0

    @property
    def next_update_trains_actor(self) -> bool:
        """Whether the next ``update`` call includes the actor step (and so reads ``bc_batch``)."""
        return (self.num_updates + 1) % self.hyperparameters.policy_delay == 0

    @property
    def needs_bc_batch(self) -> bool:
        """Whether the next ``update`` call must be given a ``bc_batch`` (a trace-BC actor step)."""
        return self.next_update_trains_actor and self._uses_bc() and self.bc_loss.target == "trace"

    def _uses_bc(self) -> bool:
        return self.bc_loss is not None and self.bc_loss.weight > 0

    def update(self, batch: TensorDictBase, bc_batch: TensorDictBase | None = None) -> dict[str, float]:
        """One TD3 gradient step on ``batch``; returns the losses as floats.

        ``loss_qvalue`` always; ``loss_actor`` (the TD3 part), and with BC ``loss_bc`` and
        ``bc_distance``, on actor steps only. ``bc_batch`` (trace rows) is read on actor steps
        of an agent whose BC target is "trace"; other agents must not be given one.
        """
        self.check_bc_batch(bc_batch)
        batch = _on(batch, self.device)
        bound = self.bound_losses
        prepared = bound.prepare(batch)
        return self.gradient_step(batch, bc_batch, critic_loss=lambda: bound.value_loss(batch, prepared),
                                  actor_loss=lambda: bound.actor_loss(prepared), bc_loss=bound.bc)

    def gradient_step(self, batch: TensorDictBase, bc_batch: TensorDictBase | None, *,
                      critic_loss: Callable[[], torch.Tensor], actor_loss: Callable[[], torch.Tensor],
                      bc_loss: Callable[[TensorDictBase], TensorDictBase]) -> dict[str, float]:
        """The step :meth:`update` takes, with the losses from the functions given (``update``'s
        are the bound losses; TorchRL's own forward path, the tests' oracle, passes its own): the
        critic step, and on every ``policy_delay``-th call the actor step with the BC term and the
        soft update of the targets."""
        actor_step = self.next_update_trains_actor
        self.num_updates += 1
        loss_qvalue = critic_loss()
        self.critic_optimizer.zero_grad(set_to_none=True)
        loss_qvalue.backward()
        self.critic_optimizer.step()
        losses = {"loss_qvalue": loss_qvalue.item()}
        if not actor_step:
            return losses

        loss_actor = actor_loss()
        total = loss_actor
        if self._uses_bc():
            bc = bc_loss(self.bc_data(batch, bc_batch))
            total = total + bc["loss_bc"]
            losses["loss_bc"] = bc["loss_bc"].item()
            losses["bc_distance"] = bc["bc_distance"].item()
        self.actor_optimizer.zero_grad(set_to_none=True)
        total.backward()
        self.actor_optimizer.step()
        self.target_updater.step()
        losses["loss_actor"] = loss_actor.item()
        return losses

    def bc_data(self, batch: TensorDictBase, bc_batch: TensorDictBase | None) -> TensorDictBase:
        """The rows the BC term reads on an actor step: the batch itself for the ``policy`` target,
        the trace rows for ``trace``."""
        return batch if self.bc_loss.target == "policy" else _on(bc_batch, self.device)

    def check_bc_batch(self, bc_batch: TensorDictBase | None) -> None:
        """A ``ValueError`` unless ``bc_batch`` is what the next update reads (:attr:`needs_bc_batch`)."""
        if bc_batch is not None and not (self._uses_bc() and self.bc_loss.target == "trace"):
            raise ValueError("bc_batch is only used by an agent with a trace BC loss of weight > 0")
        if self.needs_bc_batch and bc_batch is None:
            raise ValueError("this actor step needs bc_batch: the agent's BC target is 'trace'")

    def state_dict(self) -> dict:
        """Networks, target networks, optimisers, exploration noise scale and update counter."""
        return {
            "loss": self.loss.state_dict(),
            "actor_optimizer": self.actor_optimizer.state_dict(),
            "critic_optimizer": self.critic_optimizer.state_dict(),
            "exploration": self.exploration_module.state_dict(),
            "num_updates": self.num_updates,
        }

    def load_state_dict(self, state: dict) -> None:
        """Restores ``state_dict()`` in place (the actor module keeps its identity)."""
        missing = {"loss", "actor_optimizer", "critic_optimizer", "exploration", "num_updates"} - set(state)
        if missing:
            raise ValueError(f"TD3Agent state is missing {sorted(missing)}")
        self.loss.load_state_dict(state["loss"])
        for optimizer, saved in ((self.actor_optimizer, state["actor_optimizer"]),
                                 (self.critic_optimizer, state["critic_optimizer"])):
            optimizer.load_state_dict(saved)
            for group in optimizer.param_groups:
                group["foreach"] = True  # checkpoints from before the foreach optimisers: same numbers
        self.exploration_module.load_state_dict(state["exploration"])
        self.num_updates = int(state["num_updates"])


def make_agent(
    *,
    state_dim: int,
    map_channels: int,
    network: NetworkSpec = LIGHT,
    hyperparameters: TD3Hyperparameters = TD3Hyperparameters(),
    bc_target: str | None = None,
    bc_weight: float = 0.0,
    teacher_actors: Sequence[TensorDictModule] = (),
    device: torch.device | str = "cpu",
    world: WorldSpec | None = None,
) -> TD3Agent:
    """A ``TD3Agent`` with fresh ``make_actor``/``make_critic`` networks, in ``world`` (None: the
    default world, the car).

    Teachers: ``make_agent(state_dim=7, map_channels=2, ...)``. The student:
    ``state_dim=9, map_channels=3`` and, for BC, ``bc_target`` ("policy" or "trace"),
    ``bc_weight`` and (for "policy") the teachers' actors in ``teacher_index`` order.
    """
    world = world_spec() if world is None else world
    actor = make_actor(state_dim=state_dim, map_channels=map_channels, network=network, device=device, world=world)
    critic = make_critic(state_dim=state_dim, map_channels=map_channels, network=network, device=device, world=world)
    bc_loss = None
    if bc_target is not None:
        bc_loss = BCLoss(actor, teacher_actors, target=bc_target, weight=bc_weight)
    return TD3Agent(
        actor=actor,
        critic=critic,
        action_spec=make_action_spec(device, world),
        hyperparameters=hyperparameters,
        bc_loss=bc_loss,
        device=device,
        time_step=world.time_step,
    )
