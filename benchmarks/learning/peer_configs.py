"""The SB3 peers amtc is compared with, each a named configuration, defined here and nowhere else.

A peer is Stable-Baselines3's TD3 or SAC with ``HerReplayBuffer`` on ``GoalReaching-v0``'s goal-dict
form (:mod:`benchmarks.learning.sb3_her` runs one). What a peer's user would set is in
:class:`PeerConfig`; everything else is SB3's default.

- **Rewards.** SB3's goal envs follow Gymnasium-Robotics' sparse convention: 0 when the achieved goal
  is within the success radius of the desired one, -1 otherwise (``goal_env``). SB3's
  ``HerReplayBuffer`` recomputes a relabelled transition's reward with ``compute_reward`` but keeps
  the stored episode end, so a relabelled success does not end its episode. Under 0 / -1 that is
  harmless: staying on a relabelled goal earns 0 a step, the value of having arrived, and every
  target lies in [-1 / (1 - gamma), 0]. Under amtc's own rewards (+5 on success, else 0: ``amtc``,
  the old benchmark's setting, kept as ``td3-shipped`` for the record) the same relabelled goal pays
  +5 on every step the car stays on it, and targets reach 500 at gamma 0.99. A real success still
  ends the attempt, as in amtc's evaluation.
- **Starting point.** RL Baselines3 Zoo publishes HER hyperparameters for highway-env's
  ``parking-v0``, the goal-reaching car task closest to this one: gamma 0.95, learning rate 1e-3,
  batch 256, three hidden layers of 256, 4 relabelled goals per transition (``future``), and for
  TD3 Gaussian exploration noise of 0.2. ``td3-zoo`` and ``sac-zoo`` are those settings.
- **The tuning grid** (:data:`GRIDS`): the zoo point and one change at a time from it, plus SB3's own
  defaults with the goal-env rewards, eight configurations for each peer. The budget, the same for
  both peers, is declared in :mod:`benchmarks.learning.peer_tuning`; :data:`BEST` names the winner of
  the committed tuning runs and is what the learning-speed benchmark runs.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

ALGORITHMS = ("td3", "sac")
REWARDS = {"goal_env": (0.0, -1.0), "amtc": (5.0, 0.0)}
"""Reward conventions: (reward on reaching the goal, reward otherwise)."""


@dataclass(frozen=True)
class PeerConfig:
    """One SB3 learner's settings. ``action_noise`` is TD3's Gaussian exploration noise (SB3's [-1, 1]
    action scale); ``ent_coef`` is SAC's entropy coefficient (``"auto"``, ``"auto_0.1"`` to start
    learning it at 0.1, or a fixed number)."""

    algorithm: str
    rewards: str = "goal_env"
    gamma: float = 0.95
    learning_rate: float = 1e-3
    batch_size: int = 256
    net_arch: tuple[int, ...] = (256, 256, 256)
    n_sampled_goal: int = 4
    learning_starts: int = 100
    action_noise: float | None = None
    ent_coef: str | float | None = None
    changes: str = field(default="", compare=False)
    """What this configuration changes from its grid's starting point, in words."""

    def __post_init__(self) -> None:
        if self.algorithm not in ALGORITHMS:
            raise ValueError(f"algorithm must be one of {ALGORITHMS}, got {self.algorithm!r}")
        if self.rewards not in REWARDS:
            raise ValueError(f"rewards must be one of {tuple(REWARDS)}, got {self.rewards!r}")
        if (self.algorithm == "td3") != (self.action_noise is not None):
            raise ValueError("action_noise is set for TD3 and only for TD3")
        if (self.algorithm == "sac") != (self.ent_coef is not None):
            raise ValueError("ent_coef is set for SAC and only for SAC")

    @property
    def success_reward(self) -> float:
        return REWARDS[self.rewards][0]

    @property
    def failure_reward(self) -> float:
        return REWARDS[self.rewards][1]


_TD3_ZOO = PeerConfig("td3", action_noise=0.2, changes="RL Zoo's parking-v0 settings")
_SAC_ZOO = PeerConfig("sac", ent_coef="auto", changes="RL Zoo's parking-v0 settings")

PEERS: dict[str, PeerConfig] = {
    "td3-shipped": PeerConfig("td3", rewards="amtc", gamma=0.99, net_arch=(400, 300), action_noise=0.1,
                              changes="the old benchmark: amtc's +5 / 0 rewards, SB3's TD3 defaults, noise 0.1"),
    "td3-zoo": _TD3_ZOO,
    "td3-noise0.1": replace(_TD3_ZOO, action_noise=0.1, changes="exploration noise 0.1"),
    "td3-noise0.3": replace(_TD3_ZOO, action_noise=0.3, changes="exploration noise 0.3"),
    "td3-starts1000": replace(_TD3_ZOO, learning_starts=1000, changes="1,000 random warm-up steps"),
    "td3-goals8": replace(_TD3_ZOO, n_sampled_goal=8, changes="8 relabelled goals per transition"),
    "td3-net64": replace(_TD3_ZOO, net_arch=(64, 64), changes="64-64 networks (amtc's head)"),
    "td3-gamma0.98": replace(_TD3_ZOO, gamma=0.98, changes="gamma 0.98"),
    "td3-sb3": PeerConfig("td3", gamma=0.99, net_arch=(400, 300), action_noise=0.1,
                          changes="SB3's TD3 defaults (gamma 0.99, 400-300), noise 0.1"),
    "sac-zoo": _SAC_ZOO,
    "sac-starts1000": replace(_SAC_ZOO, learning_starts=1000, changes="1,000 random warm-up steps"),
    "sac-goals8": replace(_SAC_ZOO, n_sampled_goal=8, changes="8 relabelled goals per transition"),
    "sac-net64": replace(_SAC_ZOO, net_arch=(64, 64), changes="64-64 networks (amtc's head)"),
    "sac-gamma0.98": replace(_SAC_ZOO, gamma=0.98, changes="gamma 0.98"),
    "sac-ent-auto0.1": replace(_SAC_ZOO, ent_coef="auto_0.1", changes="entropy coefficient learned from 0.1"),
    "sac-ent0.01": replace(_SAC_ZOO, ent_coef=0.01, changes="entropy coefficient fixed at 0.01"),
    "sac-sb3": PeerConfig("sac", gamma=0.99, learning_rate=3e-4, net_arch=(256, 256), ent_coef="auto",
                          changes="SB3's SAC defaults (gamma 0.99, learning rate 3e-4, 256-256)"),
}

GRIDS: dict[str, tuple[str, ...]] = {
    "td3": ("td3-zoo", "td3-noise0.1", "td3-noise0.3", "td3-starts1000", "td3-goals8", "td3-net64",
            "td3-gamma0.98", "td3-sb3"),
    "sac": ("sac-zoo", "sac-starts1000", "sac-goals8", "sac-net64", "sac-gamma0.98", "sac-ent-auto0.1",
            "sac-ent0.01", "sac-sb3"),
}
"""Each peer's tuning grid, in the order the tuning runs them."""

BEST: dict[str, str] = {"td3": "td3-sb3", "sac": "sac-net64"}
"""Each peer's best configuration in the committed tuning runs (the grid's first while its grid is
incomplete): ``benchmarks/results/learning/peers/tuning/tuning.md``."""

LABELS = {"td3": "SB3 TD3 + HER", "sac": "SB3 SAC + HER"}


def peer(name: str) -> PeerConfig:
    """The configuration called ``name``; a ``ValueError`` naming the known ones otherwise."""
    try:
        return PEERS[name]
    except KeyError:
        raise ValueError(f"unknown peer {name!r}; known: {', '.join(PEERS)}") from None


def label(name: str) -> str:
    """A peer's name for tables and figures, e.g. ``SB3 TD3 + HER (td3-zoo)``."""
    return f"{LABELS[peer(name).algorithm]} ({name})"
