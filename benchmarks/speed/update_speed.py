"""Time the trainer's gradient step against a minimal plain-PyTorch TD3 step of the same work.

For each preset (``--preset``, default ``default`` and ``cpu-random``) the benchmark fills the
run's own replay buffers by running its own collection for a few episodes (exploration
policies, hindsight copies, n-step rows, the teacher's traces: what ``store`` writes), then times,
for the student and the first teacher:

- **trainer**: ``amtc.experiment.train.update``, exactly the gradient steps the training loop
  runs: sampling from the real buffers (:class:`amtc.learning.replay.BatchSampler`), the
  agent's ``TD3Agent.update`` (clipped n-step targets, the BC term on a trace batch, Adam, the
  soft target update) and the losses read back as floats;
- **TorchRL path** (``--torchrl``): the same with TorchRL's ``TD3Loss.value_loss`` /
  ``actor_loss`` and the BC module called as they are (``tests/td3_oracle.py``, the oracle the
  package's bound losses are held to; the trainer's step before them);
- **minimal**: :class:`MinimalTD3`, the same update written directly in PyTorch, as a
  CleanRL-style script would: the same network classes called as plain modules (two critic
  modules, a deep-copied target of each), the inputs computed once per batch, rows gathered
  from plain tensors with ``torch.randint``, default Adam, one ``lerp_`` per target tensor.

The implementations alternate repeat by repeat, so a change of machine load hits each; the
figure is the median over ``--repeats`` of the mean time of ``--steps`` consecutive gradient
steps (an even number: the actor steps every second one).

    python -m benchmarks.speed.update_speed                              # both presets
    python -m benchmarks.speed.update_speed --preset default --torchrl   # and the TorchRL path
    python -m benchmarks.speed.update_speed --preset 1-teacher --repeats 3 --steps 4   # the paper's networks
    python -m benchmarks.speed.update_speed --preset default --override network.map_view=crop
    python -m benchmarks.speed.update_speed --levers                     # what each part of the fast path buys
"""

from __future__ import annotations

import argparse
import copy
import statistics
import time
import types

import torch
from torch import nn
from torch.nn import functional as F
from torchrl.objectives import SoftUpdate

from amtc.envs.raster import MAP_PIXELS
from amtc.experiment.builders import (
    make_agents,
    make_buffers,
    make_env,
    make_n_step,
    make_policies,
    make_relabeller,
    reads_maps,
)
from amtc.experiment.train import TURNS_PER_BATCH, store, update
from amtc.learning.replay import MAP_KEYS, BatchSampler, packs_maps, unpack_maps
from amtc.learning.td3 import TD3Agent
from amtc.learning.trials import TrialAssembler
from amtc.rollout.collector import make_collector
from amtc.rollout.policy import CurriculumPolicy
from amtc.rollout.rows import STUDENT_GROUP, teacher_group
from amtc.runs.config import load_config, preset_names
from amtc.runs.sections import Config
from tests.td3_oracle import torchrl_update

PRESETS = ("default", "cpu-random")


def fill_buffers(config: Config, episodes: int) -> tuple[dict, dict[str, TD3Agent]]:
    """The run's buffers after ``episodes`` episodes of its own collection and storing (its
    agents' exploration policies, untrained), and those agents."""
    torch.manual_seed(config.seed)
    buffers, agents = make_buffers(config), make_agents(config, torch.device("cpu"))
    env = make_env(config)
    policy = CurriculumPolicy(make_policies(config, agents, explore=True), config.game.n_teachers)
    collector = make_collector(env, policy, frames_per_batch=config.collector.num_envs * TURNS_PER_BATCH)
    assembler = TrialAssembler(config.collector.num_envs)
    relabeller, n_step = make_relabeller(config), make_n_step(config)
    done = 0
    try:
        for batch in collector:
            for trial in assembler.add(batch):
                store(trial, buffers, relabeller, reads_maps(config), drives=config.her.traces, n_step=n_step)
            done += int(batch["next", "episode_done"].sum())
            if done >= episodes:
                break
    finally:
        collector.shutdown()
        env.close()
    return buffers, agents


class PlainRows:
    """A buffer's filled rows as plain tensors, sampled with ``torch.randint`` and indexing."""

    def __init__(self, buffer, keys):
        stored = buffer.storage._storage[: len(buffer)]
        self.packed = packs_maps(buffer)
        self.batch_size = buffer.batch_size
        self.rows = {key: stored.get(key).clone() for key in keys if key in stored.keys(True, True)}

    def sample(self) -> dict:
        index = torch.randint(0, next(iter(self.rows.values())).shape[0], (self.batch_size,))
        rows = {key: tensor[index] for key, tensor in self.rows.items()}
        if self.packed:
            for key in MAP_KEYS:
                if key in rows:
                    rows[key] = unpack_maps(rows[key], MAP_PIXELS, MAP_PIXELS)
        return rows


class MinimalTD3:
    """One agent's update written directly in PyTorch: TD3 (twin critics, target smoothing,
    clipped double-Q target with ``gamma ** m`` for n-step rows, clipped to the return range,
    the actor every ``policy_delay``-th step) plus the trace BC term, on the agent's network
    classes with the inputs computed once per batch."""

    KEYS = ("state", "occupancy", "action", ("next", "state"), ("next", "occupancy"), ("next", "reward"),
            ("next", "terminated"), "steps_to_next_obs")

    def __init__(self, agent: TD3Agent, buffer, trace_buffer=None):
        hyper = agent.hyperparameters
        self.hyper, self.gamma = hyper, hyper.gamma
        self.low, self.high = agent.action_spec.space.low, agent.action_spec.space.high
        self.target_range = hyper.target_range or (-float("inf"), float("inf"))
        self.actor = copy.deepcopy(agent.actor.module)
        self.critics = nn.ModuleList([copy.deepcopy(agent.loss.qvalue_network.module) for _ in range(2)])
        with torch.no_grad():  # the agent's own twin critics, so both implementations start equal
            for index, critic in enumerate(self.critics):
                for name, tensor in critic.named_parameters():
                    tensor.copy_(agent.loss.qvalue_network_params.get(("module", *name.split(".")))[index])
        self.target_actor = copy.deepcopy(self.actor).requires_grad_(False)
        self.target_critics = copy.deepcopy(self.critics).requires_grad_(False)
        self.actor_optimizer = torch.optim.Adam(self.actor.parameters(), lr=hyper.actor_lr, foreach=True)
        self.critic_optimizer = torch.optim.Adam(self.critics.parameters(), lr=hyper.critic_lr, foreach=True)
        self.bc_weight = agent.bc_loss.weight if agent.bc_loss is not None and agent.bc_loss.target == "trace" else 0.0
        self.rows = PlainRows(buffer, self.KEYS)
        self.trace = PlainRows(trace_buffer, ("state", "occupancy", "action")) if self.bc_weight else None
        self.num_updates = 0

    def update(self) -> tuple[float, float | None]:
        """One gradient step; returns the critic loss and (on actor steps) the actor loss."""
        self.num_updates += 1
        actor_step = self.num_updates % self.hyper.policy_delay == 0
        trace = self.trace.sample() if actor_step and self.trace is not None else None
        b = self.rows.sample()
        prepare = self.actor.encoder.prepare
        inputs, next_inputs = prepare(b["state"], b["occupancy"]), prepare(b["next", "state"], b["next", "occupancy"])
        action = b["action"]
        with torch.no_grad():
            noise = (torch.randn_like(action) * self.hyper.policy_noise).clamp(-self.hyper.noise_clip,
                                                                               self.hyper.noise_clip)
            next_action = (self.target_actor.act(next_inputs) + noise).clamp(self.low, self.high)
            next_q = torch.min(*(critic.value(next_inputs, next_action) for critic in self.target_critics))
            steps = b.get("steps_to_next_obs")
            discount = self.gamma if steps is None else self.gamma ** steps
            target = (b["next", "reward"] + discount * (~b["next", "terminated"]) * next_q).clamp(*self.target_range)
        critic_loss = sum(F.mse_loss(critic.value(inputs, action), target) for critic in self.critics)
        self.critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_optimizer.step()
        if not actor_step:
            return critic_loss.item(), None
        actor_loss = -self.critics[0].value(inputs, self.actor.act(inputs)).mean()
        if trace is not None:
            cloned = self.actor.act(prepare(trace["state"], trace["occupancy"]))
            actor_loss = actor_loss + self.bc_weight * (cloned - trace["action"]).pow(2).sum(-1).mean()
        self.actor_optimizer.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_optimizer.step()
        with torch.no_grad():
            for source, target_net in ((self.actor, self.target_actor), (self.critics, self.target_critics)):
                for p, p_target in zip(source.parameters(), target_net.parameters()):
                    p_target.lerp_(p, self.hyper.tau)
        return critic_loss.item(), actor_loss.item()


def _seconds_per_step(step, steps: int) -> float:
    start = time.perf_counter()
    step(steps)
    return (time.perf_counter() - start) / steps


def measure_preset(preset: str = "default", *, episodes: int = 16, repeats: int = 7, steps: int = 32,
                   torchrl: bool = False, overrides: tuple[str, ...] = ()) -> list[dict]:
    """Seconds per gradient step of the trainer, the minimal step (and the TorchRL path), for the
    preset's student and first teacher, on buffers its own collection filled."""
    if steps % 2:
        raise ValueError(f"steps must be even (the actor steps every second one), got {steps}")
    config = load_config(preset, overrides)
    buffers, agents = fill_buffers(config, episodes)
    reference_agents = None
    if torchrl:
        torch.manual_seed(config.seed)
        reference_agents = make_agents(config, torch.device("cpu"))
        for agent in reference_agents.values():
            _on_torchrl_path(agent)
    samplers = {group: BatchSampler(buffer) for group, buffer in buffers.items()}
    results = []
    for group in (STUDENT_GROUP, teacher_group(0)):
        if group not in agents:
            continue
        student = group == STUDENT_GROUP
        trace, trace_buffer = (samplers.get("trace"), buffers.get("trace")) if student else (None, None)
        plain = MinimalTD3(agents[group], buffers[group], trace_buffer)
        runners = {"trainer": lambda n, a=agents[group], s=samplers[group], t=trace: update(a, s, n, t),
                   "minimal": lambda n, m=plain: [m.update() for _ in range(n)]}
        if reference_agents is not None:
            runners["torchrl"] = (lambda n, a=reference_agents[group], b=buffers[group], t=trace_buffer:
                                  update(a, b, n, t))
        for run in runners.values():
            run(steps)
        times = {name: [] for name in runners}
        for _ in range(repeats):
            for name, run in runners.items():
                times[name].append(_seconds_per_step(run, steps))
        medians = {name: statistics.median(values) for name, values in times.items()}
        results.append({"preset": preset, "group": group, "batch_size": config.td3.batch_size,
                        "threads": torch.get_num_threads(), "repeats": repeats, "steps": steps,
                        **{f"{name}_s": value for name, value in medians.items()},
                        "trainer_over_minimal": medians["trainer"] / medians["minimal"],
                        **({"torchrl_over_minimal": medians["torchrl"] / medians["minimal"]} if torchrl else {})})
    return results


LEVERS = ("TorchRL TD3Loss, buffer.sample, loop Adam, SoftUpdate", "+ foreach Adam and soft update",
          "+ BatchSampler", "+ bound losses (the trainer)")
"""The fast path's parts, added one at a time (each row of ``measure_levers`` adds the next)."""


def _on_torchrl_path(agent: TD3Agent) -> None:
    """``agent.update`` through TorchRL's own forward path (the tests' oracle) instead of the bound losses."""
    agent.update = types.MethodType(lambda self, batch, bc_batch=None: torchrl_update(self, batch, bc_batch), agent)


def _with_levers(agent: TD3Agent, count: int) -> None:
    """Take the last ``len(LEVERS) - 1 - count`` parts of the fast path off ``agent``."""
    if count < 3:
        _on_torchrl_path(agent)
    if count < 1:
        for optimizer in (agent.actor_optimizer, agent.critic_optimizer):
            for group in optimizer.param_groups:
                group["foreach"] = False
        agent.target_updater.step = types.MethodType(SoftUpdate.step, agent.target_updater)


def measure_levers(preset: str = "default", *, episodes: int = 16, repeats: int = 7, steps: int = 32) -> list[dict]:
    """Seconds per student gradient step with the fast path's parts added one by one
    (:data:`LEVERS`), each on its own agent, on the same buffers; the rows alternate."""
    config = load_config(preset)
    buffers, _ = fill_buffers(config, episodes)
    samplers = {group: BatchSampler(buffer) for group, buffer in buffers.items()}
    runners = []
    for count in range(len(LEVERS)):
        torch.manual_seed(config.seed)
        agent = make_agents(config, torch.device("cpu"))[STUDENT_GROUP]
        _with_levers(agent, count)
        source = samplers if count >= 2 else buffers
        runners.append(lambda n, a=agent, s=source: update(a, s[STUDENT_GROUP], n, s.get("trace")))
    for run in runners:
        run(steps)
    times = [[] for _ in runners]
    for _ in range(repeats):
        for index, run in enumerate(runners):
            times[index].append(_seconds_per_step(run, steps))
    return [{"preset": preset, "lever": lever, "student_s": statistics.median(values)}
            for lever, values in zip(LEVERS, times)]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", action="append", choices=preset_names(),
                        help=f"repeatable; default: {' and '.join(PRESETS)}")
    parser.add_argument("--override", action="append", default=[], metavar="KEY=VALUE",
                        help="a config override for every preset, e.g. network.map_view=crop (repeatable)")
    parser.add_argument("--torchrl", action="store_true", help="also time TorchRL's TD3Loss forward path (the oracle)")
    parser.add_argument("--episodes", type=int, default=16, help="episodes of collection that fill the buffers")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--steps", type=int, default=32, help="gradient steps per repeat (even)")
    parser.add_argument("--threads", type=int, default=1, help="torch.set_num_threads, as training uses")
    parser.add_argument("--levers", action="store_true",
                        help="the student's step with the fast path's parts added one at a time")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    if args.levers:
        for preset in args.preset or PRESETS:
            rows = measure_levers(preset, episodes=args.episodes, repeats=args.repeats, steps=args.steps)
            print(f"{preset} student, median of {args.repeats} x {args.steps} gradient steps:")
            for row in rows:
                print(f"  {row['lever']:<58} {1000 * row['student_s']:7.2f} ms")
        return
    for preset in args.preset or PRESETS:
        for r in measure_preset(preset, episodes=args.episodes, repeats=args.repeats, steps=args.steps,
                                torchrl=args.torchrl, overrides=tuple(args.override)):
            print(f"{r['preset']} {r['group']}, batch {r['batch_size']}, {r['threads']} thread(s), "
                  f"median of {r['repeats']} x {r['steps']} gradient steps:")
            print(f"  trainer (amtc.experiment.train.update): {1000 * r['trainer_s']:7.2f} ms")
            if "torchrl_s" in r:
                print(f"  TorchRL TD3Loss forward path:           {1000 * r['torchrl_s']:7.2f} ms   "
                      f"({r['torchrl_over_minimal']:.2f}x minimal)")
            print(f"  minimal plain PyTorch:                  {1000 * r['minimal_s']:7.2f} ms")
            print(f"  ratio trainer / minimal:                {r['trainer_over_minimal']:7.2f}   (goal: at most 1.5)")


if __name__ == "__main__":
    main()
