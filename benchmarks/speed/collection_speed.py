"""Env steps per second during collection, against the random-action game, in one run.

(1) the raw AEC game under uniform random actions (one game in this process, the acting agent
observed each turn); (1b) two such games at once, one per process, their rates summed: what the
machine's cores give the bare game; (2) TorchRL's generic ``PettingZooWrapper`` over one game
with a ``Collector`` and a random policy; (3) the lean adapter (:mod:`amtc.rollout.batch_env`) over
``num_envs`` games with a ``Collector`` and the default preset's exploration policies (light
networks with car-frame features, Ornstein-Uhlenbeck noise), for each ``--num-envs`` and each
``--processes`` (the games split over that many processes, ``collector.processes``); (4) the
same at the largest ``num_envs`` in one process with uniform random actions instead of the
networks, which separates the networks' cost from the adapter's and the collector's; (5) (3) at the
smallest ``num_envs`` with TorchRL's own exploration modules (``TensorDictSequential(actor, noise)``)
instead of :class:`amtc.learning.fast_exploration.FastExploration`, the same actions; (6) (3) at the
smallest ``num_envs`` with the maps drawn, as before the games' ``maps=False`` (the adapter's games
draw none when the networks read the state alone, as the default's do); (1c) the raw game without
maps, what that alone gives the bare game. Goal: (3) >= 50% of (1). Run:
``python -m benchmarks.speed.collection_speed [--num-envs 8 32 64] [--processes 1 2]``. torch runs on
one thread, as in training.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch
from torchrl.collectors import Collector
from torchrl.envs import PettingZooWrapper
from torchrl.envs.utils import RandomPolicy

from amtc import teacher_student_v0
from amtc.experiment.builders import game_kwargs, make_agents, make_policies
from amtc.rollout.batch_env import TeacherStudentBatchEnv
from amtc.rollout.collector import make_collector
from amtc.rollout.policy import CurriculumPolicy
from amtc.runs.config import load_config


def _game(turns: int, seed: int, maps: bool = True) -> float:
    game = teacher_student_v0.raw_env(layout="random", maps=maps)
    game.reset(seed=seed)
    rng = np.random.default_rng(seed)
    actions = rng.uniform([0, -0.6], [1, 0.6], size=(turns, 2))
    start = time.perf_counter()
    for action in actions:
        if all(game.terminations.values()):
            game.reset()
        game.observe(game.agent_selection)
        game.step(action)
    rate = turns / (time.perf_counter() - start)
    game.close()
    return rate


_PAIR_CHILD = (
    "import sys\n"
    "from benchmarks.speed.collection_speed import _game\n"
    "print('ready', flush=True)\n"
    "sys.stdin.readline()\n"
    "print(_game(int(sys.argv[1]), int(sys.argv[2])), flush=True)\n"
)


def _game_pair(turns: int, seed: int) -> float:
    """(1b): two raw games at once in two processes, started together; their rates summed."""
    repo = Path(__file__).resolve().parents[2]
    children = [subprocess.Popen([sys.executable, "-c", _PAIR_CHILD, str(turns), str(seed + k)], cwd=repo,
                                 stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
                for k in range(2)]
    for child in children:
        assert child.stdout.readline().strip() == "ready"
    for child in children:
        child.stdin.write("go\n")
        child.stdin.flush()
    rates = []
    for child in children:
        output, _ = child.communicate(timeout=600)
        if child.returncode != 0:
            raise RuntimeError(f"the paired game process failed with exit code {child.returncode}")
        rates.append(float(output.strip().splitlines()[-1]))
    return sum(rates)


def _collect(collector, batches: int) -> float:
    iterator = iter(collector)
    next(iterator)
    frames = 0
    start = time.perf_counter()
    for _ in range(batches):
        frames += next(iterator).numel()
    rate = frames / (time.perf_counter() - start)
    collector.shutdown()
    return rate


def _wrapper(batches: int, seed: int) -> float:
    game = teacher_student_v0.raw_env(layout="random")
    env = PettingZooWrapper(env=game, use_mask=True, seed=seed,
                            group_map={"teacher": ["teacher_0"], "student": ["student_0"]})
    collector = Collector(env, RandomPolicy(env.full_action_spec), frames_per_batch=256, total_frames=-1)
    return _collect(collector, batches)


def _adapter(batches: int, seed: int, num_envs: int, explore: bool = True, processes: int = 1,
             torchrl_policy: bool = False, maps: bool = False) -> float:
    config = load_config(None, [f"collector.num_envs={num_envs}", f"collector.processes={processes}",
                                "game.layout=random", "game.teacher_steps=250", "game.student_steps=375",
                                f"seed={seed}"])
    torch.manual_seed(seed)
    agents = make_agents(config, torch.device("cpu"))
    env = TeacherStudentBatchEnv(config.collector.num_envs, curriculum=config.game.curriculum, seed=config.seed,
                                 processes=config.collector.processes, **{**game_kwargs(config), "maps": maps})
    policies = make_policies(config, agents, explore=explore)
    if torchrl_policy:  # TorchRL's TensorDictSequential(actor, noise) instead of FastExploration
        policies = {group: agents[group].exploration_policy for group in policies}
    policy = CurriculumPolicy(policies, config.game.n_teachers)
    rate = _collect(make_collector(env, policy, frames_per_batch=num_envs * 32), batches)
    env.close()
    return rate


def adapter_key(num_envs: int, processes: int) -> str:
    return f"adapter_{num_envs}_{processes}"


def measure(repeats: int = 3, turns: int = 3000, batches: int = 10,
            num_envs: tuple[int, ...] = (8, 32, 64), processes: tuple[int, ...] = (1, 2)) -> dict[str, float]:
    """Medians over ``repeats`` of every rate; the repeats interleave all settings."""
    torch.set_num_threads(1)
    widest = max(num_envs)
    settings = [(n, p) for n in num_envs for p in processes if p <= n]
    rates: dict[str, list[float]] = {"game": [], "game_no_maps": [], "game_pair": [], "wrapper": [], "uniform": [],
                                     "torchrl_policy": [], "maps_drawn": []}
    rates |= {adapter_key(n, p): [] for n, p in settings}
    for repeat in range(repeats):
        rates["game"].append(_game(turns, repeat))
        rates["game_no_maps"].append(_game(turns, repeat, maps=False))
        rates["game_pair"].append(_game_pair(2 * turns, repeat))
        rates["wrapper"].append(_wrapper(batches, repeat))
        for n, p in settings:
            rates[adapter_key(n, p)].append(_adapter(batches, repeat, n, processes=p))
        rates["uniform"].append(_adapter(batches, repeat, widest, explore=False))
        rates["torchrl_policy"].append(_adapter(batches, repeat, min(num_envs), torchrl_policy=True))
        rates["maps_drawn"].append(_adapter(batches, repeat, min(num_envs), maps=True))
    return {name: statistics.median(values) for name, values in rates.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--num-envs", type=int, nargs="+", default=[8, 32, 64])
    parser.add_argument("--processes", type=int, nargs="+", default=[1, 2])
    args = parser.parse_args()
    r = measure(args.repeats, num_envs=tuple(args.num_envs), processes=tuple(args.processes))
    game, widest = r["game"], max(args.num_envs)
    print(f"| collection | env steps/s (median of {args.repeats}) | / (1) |\n|---|---|---|")
    rows = [("(1) raw game, random actions", game),
            ("(1c) raw game without maps (maps=False), random actions", r["game_no_maps"]),
            ("(1b) two raw games at once, one per process (summed)", r["game_pair"]),
            ("(2) PettingZooWrapper + Collector, random policy", r["wrapper"])]
    rows += [(f"(3) lean adapter ({n} games, {p} process{'es' if p > 1 else ''}) + Collector, "
              "exploration policies", r[adapter_key(n, p)])
             for n in args.num_envs for p in args.processes if p <= n]
    rows += [(f"(4) lean adapter ({widest} games, 1 process) + Collector, uniform random actions", r["uniform"]),
             (f"(5) as (3) with {min(args.num_envs)} games, 1 process, TorchRL's exploration modules as they are "
              "(the policy before FastExploration)", r["torchrl_policy"]),
             (f"(6) as (3) with {min(args.num_envs)} games, 1 process, the maps drawn though the networks do not "
              "read them (before maps=False)", r["maps_drawn"])]
    for name, rate in rows:
        print(f"| {name} | {rate:.0f} | {rate / game:.2f} |")
    print("\nGoal: (3) / (1) >= 0.50. (3) draws no maps (its networks read the state alone); (1c) / (1) is what "
          "that alone gives the bare game.")


if __name__ == "__main__":
    main()
