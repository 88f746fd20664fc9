"""Time one TD3 update: the TorchRL agent (``amtc.learning.td3.TD3Agent``) against plain PyTorch.

Both run the same work on the same network classes (``amtc.learning.networks.ConvActor``/``ConvCritic``)
and the same random batch of flat-key rows: a critic step every update (twin critics, target
policy smoothing, squared error, Adam), an actor step every 2nd update, and after each actor
step the soft update of the targets. Reported: the median over ``repeats`` of the mean time of
``updates`` consecutive updates (an even number, so actor steps are counted fairly), after
``warmup`` updates.

    python benchmarks/update_speed.py --network paper --batch 512 --threads 1
    python benchmarks/update_speed.py --network light --batch 128 --threads 1
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import statistics
import time

import torch
from tensordict import TensorDict
from torch import nn

from amtc.learning.networks import MAP_SIZE, MAP_VIEWS, PRESETS, ConvActor, ConvCritic, NetworkSpec, make_action_spec
from amtc.learning.td3 import TD3Hyperparameters, make_agent


def random_batch(*, batch_size: int, state_dim: int, map_channels: int, generator: torch.Generator) -> TensorDict:
    """Flat-key transitions with the replay buffer's dtypes and shapes (random contents)."""
    spec = make_action_spec()
    low, high = spec.space.low, spec.space.high

    def state():
        return torch.randn(batch_size, state_dim, generator=generator)

    def occupancy():
        return (torch.rand(batch_size, map_channels, MAP_SIZE, MAP_SIZE, generator=generator) < 0.1).to(torch.uint8)

    done = torch.rand(batch_size, 1, generator=generator) < 0.05
    return TensorDict(
        {
            "state": state(),
            "occupancy": occupancy(),
            "action": low + (high - low) * torch.rand(batch_size, 2, generator=generator),
            ("next", "state"): state(),
            ("next", "occupancy"): occupancy(),
            ("next", "reward"): torch.randn(batch_size, 1, generator=generator),
            ("next", "done"): done,
            ("next", "terminated"): done.clone(),
            ("next", "truncated"): torch.zeros(batch_size, 1, dtype=torch.bool),
        },
        batch_size=[batch_size],
    )


class PlainTD3:
    """The same TD3 update written directly in PyTorch (the reference for TorchRL's overhead)."""

    def __init__(self, *, state_dim: int, map_channels: int, network: NetworkSpec, hyper: TD3Hyperparameters):
        spec = make_action_spec()
        self.low, self.high = spec.space.low, spec.space.high
        self.hyper = hyper
        self.actor = ConvActor(
            state_dim=state_dim, map_channels=map_channels, network=network, action_low=self.low, action_high=self.high
        )
        self.critics = nn.ModuleList(
            [ConvCritic(state_dim=state_dim, map_channels=map_channels, network=network) for _ in range(2)]
        )
        self.target_actor = copy.deepcopy(self.actor).requires_grad_(False)
        self.target_critics = copy.deepcopy(self.critics).requires_grad_(False)
        self.actor_optimizer = torch.optim.Adam(self.actor.parameters(), lr=hyper.actor_lr)
        self.critic_optimizer = torch.optim.Adam(self.critics.parameters(), lr=hyper.critic_lr)
        self.num_updates = 0

    def update(self, batch: TensorDict) -> None:
        self.num_updates += 1
        state, occupancy, action = batch["state"], batch["occupancy"], batch["action"]
        with torch.no_grad():
            noise = (torch.randn_like(action) * self.hyper.policy_noise).clamp(
                -self.hyper.noise_clip, self.hyper.noise_clip
            )
            next_state, next_occupancy = batch["next", "state"], batch["next", "occupancy"]
            next_action = (self.target_actor(next_state, next_occupancy) + noise).clamp(self.low, self.high)
            next_q = torch.min(
                *(critic(next_state, next_occupancy, next_action) for critic in self.target_critics)
            )
            not_terminated = (~batch["next", "terminated"]).to(torch.float32)
            target = batch["next", "reward"] + self.hyper.gamma * not_terminated * next_q
        critic_loss = sum(
            nn.functional.mse_loss(critic(state, occupancy, action), target) for critic in self.critics
        )
        self.critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_optimizer.step()
        if self.num_updates % self.hyper.policy_delay:
            return
        actor_loss = -self.critics[0](state, occupancy, self.actor(state, occupancy)).mean()
        self.actor_optimizer.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_optimizer.step()
        with torch.no_grad():
            for source, target_net in ((self.actor, self.target_actor), (self.critics, self.target_critics)):
                for p, p_target in zip(source.parameters(), target_net.parameters()):
                    p_target.lerp_(p, self.hyper.tau)


def _mean_update_seconds(update, batch, updates: int) -> float:
    start = time.perf_counter()
    for _ in range(updates):
        update(batch)
    return (time.perf_counter() - start) / updates


def measure(
    *,
    network: str = "paper",
    batch_size: int = 512,
    student: bool = True,
    warmup: int = 2,
    repeats: int = 7,
    updates: int = 4,
    seed: int = 0,
    vmap_critics: bool = False,
    map_view: str = "full",
) -> dict:
    """Seconds per TD3 update, TorchRL agent vs plain PyTorch, on one batch of random rows.

    The two implementations alternate repeat by repeat, so a change in machine load hits both.
    """
    if warmup % 2:
        raise ValueError(f"warmup must be even (so each repeat starts on a critic-only update), got {warmup}")
    if updates % 2:
        raise ValueError(f"updates must be even (actor every 2nd update), got {updates}")
    if network not in PRESETS:
        raise ValueError(f"network must be one of {sorted(PRESETS)}, got {network!r}")
    state_dim, map_channels = (9, 3) if student else (7, 2)
    spec = dataclasses.replace(PRESETS[network], map_view=map_view)
    torch.manual_seed(seed)
    hyper = TD3Hyperparameters()
    agent = make_agent(
        state_dim=state_dim,
        map_channels=map_channels,
        network=spec,
        hyperparameters=hyper,
        vmap_critics=vmap_critics,
    )
    plain = PlainTD3(state_dim=state_dim, map_channels=map_channels, network=spec, hyper=hyper)
    generator = torch.Generator().manual_seed(seed)
    batch = random_batch(batch_size=batch_size, state_dim=state_dim, map_channels=map_channels, generator=generator)
    for _ in range(warmup):
        agent.update(batch)
        plain.update(batch)
    torchrl_times, plain_times = [], []
    for _ in range(repeats):
        torchrl_times.append(_mean_update_seconds(agent.update, batch, updates))
        plain_times.append(_mean_update_seconds(plain.update, batch, updates))
    torchrl_s, plain_s = statistics.median(torchrl_times), statistics.median(plain_times)
    return {
        "network": network,
        "map_view": map_view,
        "batch_size": batch_size,
        "group": "student" if student else "teacher",
        "threads": torch.get_num_threads(),
        "vmap_critics": vmap_critics,
        "repeats": repeats,
        "updates_per_repeat": updates,
        "torchrl_update_s": torchrl_s,
        "plain_update_s": plain_s,
        "torchrl_over_plain": torchrl_s / plain_s,
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--network", choices=sorted(PRESETS), default="paper")
    parser.add_argument("--batch", type=int, default=512)
    parser.add_argument("--teacher", action="store_true", help="teacher shapes (7, 2 channels) instead of student")
    parser.add_argument("--threads", type=int, default=1, help="torch.set_num_threads for this run")
    parser.add_argument("--warmup", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--updates", type=int, default=4, help="updates per repeat (even)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--vmap-critics", action="store_true", help="TorchRL's vmapped twin critics")
    parser.add_argument("--map-view", choices=MAP_VIEWS, default="full", help="what of the map the networks see")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    result = measure(
        network=args.network,
        batch_size=args.batch,
        student=not args.teacher,
        warmup=args.warmup,
        repeats=args.repeats,
        updates=args.updates,
        seed=args.seed,
        vmap_critics=args.vmap_critics,
        map_view=args.map_view,
    )
    print(
        f"{result['group']} {result['network']} (map view {result['map_view']}) batch {result['batch_size']}, {result['threads']} threads, "
        f"median of {result['repeats']} x {result['updates_per_repeat']} updates"
        + (", vmapped critics" if result["vmap_critics"] else "")
    )
    print(f"  torchrl TD3Agent.update: {1000 * result['torchrl_update_s']:8.1f} ms")
    print(f"  plain PyTorch TD3:       {1000 * result['plain_update_s']:8.1f} ms")
    print(f"  ratio torchrl / plain:   {result['torchrl_over_plain']:8.3f}")


if __name__ == "__main__":
    main()
