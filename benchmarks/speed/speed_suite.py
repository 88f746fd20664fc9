"""All speed benchmarks in one run, one after another, written to one Markdown file.

    python -m benchmarks.speed.speed_suite                    # benchmarks/results/speed/speed.md, a few minutes
    python -m benchmarks.speed.speed_suite --quick --out /tmp/speed.md   # a short check that it all runs

Runs ``measure()`` of ``benchmarks/speed/world_speed.py`` (physics, analytic maps, camera maps),
``game_speed.py`` (the AEC game over the bare world), ``collection_speed.py`` (raw game, two raw
games in two processes, TorchRL's generic wrapper, the lean adapter in one and two processes) and
``update_speed.py`` (the trainer's gradient step against a minimal PyTorch one, default and
cpu-random presets), and writes their medians, the ratios and the goals of the
earlier issues with the date and the machine. torch runs on one thread, as in training.
``--quick`` uses tiny sizes: its figures are noisy and only show that the suite runs.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import shlex
import sys
import time
from pathlib import Path

import torch

from amtc.runs.files import atomic_write_bytes
from benchmarks.speed import collection_speed, game_speed, update_speed, world_speed

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "results" / "speed" / "speed.md"

PROFILES = {
    "full": {
        "world": dict(repeats=5, steps=2000),
        "game": dict(repeats=5, steps=3000),
        "collection": dict(repeats=5, num_envs=(8, 32, 64, 96), processes=(1, 2)),
        "update": [dict(preset="default", repeats=7, steps=32, torchrl=True),
                   dict(preset="cpu-random", repeats=5, steps=16, torchrl=True)],
    },
    "quick": {
        "world": dict(repeats=1, steps=200),
        "game": dict(repeats=1, steps=300),
        "collection": dict(repeats=1, turns=300, batches=1, num_envs=(2,), processes=(1, 2)),
        "update": [dict(preset="default", episodes=8, repeats=1, steps=2, overrides=("td3.batch_size=16",))],
    },
}


def run_suite(profile: dict) -> dict:
    """Every benchmark's ``measure()`` result, and the seconds each took."""
    torch.set_num_threads(1)
    results: dict = {"seconds": {}}
    steps = [
        ("world", lambda: world_speed.measure(**profile["world"])),
        ("game", lambda: game_speed.measure(**profile["game"])),
        ("collection", lambda: collection_speed.measure(**profile["collection"])),
        ("update", lambda: [r for kwargs in profile["update"] for r in update_speed.measure_preset(**kwargs)]),
    ]
    for name, measure in steps:
        start = time.perf_counter()
        results[name] = measure()
        torch.set_num_threads(1)
        results["seconds"][name] = time.perf_counter() - start
    return results


def _cpu_name() -> str:
    """The CPU model from /proc/cpuinfo (Linux), else what ``platform`` knows."""
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        for line in cpuinfo.read_text(encoding="utf-8", errors="replace").splitlines():
            if line.startswith("model name"):
                return line.partition(":")[2].strip()
    return platform.processor()


def machine_info() -> dict:
    return {"cores": os.cpu_count(), "platform": platform.platform(), "processor": _cpu_name(),
            "python": platform.python_version(), "torch": torch.__version__,
            "torch_threads": torch.get_num_threads()}


def _num(value, spec: str = ",.0f") -> str:
    return "n/a" if value is None else format(value, spec)


def _goal(value, ok: bool | None) -> str:
    return "n/a" if value is None else ("met" if ok else "NOT met")


def _ratio_line(label: str, value, spec: str, goal: str, ok) -> str:
    return f"- {label} = {_num(value, spec)} (goal {goal}: {_goal(value, ok)})"


def _adapter_settings(collection: dict) -> list[tuple[int, int]]:
    """(games, processes) of every lean-adapter run with the networks."""
    return sorted(tuple(int(part) for part in key.split("_")[1:]) for key in collection
                  if key.startswith("adapter_"))


def _over(collection: dict, key: str, baseline: str = "game"):
    base, value = collection.get(baseline), collection.get(key)
    return value / base if base and value is not None else None


def _collection_rows(collection: dict) -> list[str]:
    """Rows (1b)-(4) of the collection table: the paired game, the generic wrapper and the lean adapter."""
    rows = [("(1b) two raw games at once, one per process (rates summed)", "game_pair"),
            ("(2) TorchRL `PettingZooWrapper` + `Collector`, random policy", "wrapper")]
    rows += [(f"(3) lean adapter ({n} games, {p} process{'es' if p > 1 else ''}) + `Collector`, "
              "exploration policies", collection_speed.adapter_key(n, p))
             for n, p in _adapter_settings(collection)]
    widest = max((n for n, _ in _adapter_settings(collection)), default=None)
    rows.append((f"(4) lean adapter ({widest} games, 1 process) + `Collector`, uniform random actions", "uniform"))
    smallest = min((n for n, _ in _adapter_settings(collection)), default=None)
    rows.append((f"(5) as (3), {smallest} games, 1 process, TorchRL's exploration modules (before `FastExploration`)",
                 "torchrl_policy"))
    return [f"| {label} | {_num(collection.get(key))} | {_num(_over(collection, key), '.2f')} |"
            for label, key in rows]


def _collection_goal(collection: dict) -> list[str]:
    """The goal lines: the best adapter setting with the networks against the raw game, in one
    process and in several (the latter also against the paired game, what two cores give)."""
    settings = _adapter_settings(collection)
    if not settings:
        return [_ratio_line("(3) / (1)", None, ".2f", ">= 0.50", None)]
    lines = []
    for group in ([s for s in settings if s[1] == 1], [s for s in settings if s[1] > 1]):
        if not group:
            continue
        best = max(group, key=lambda s: _over(collection, collection_speed.adapter_key(*s)) or 0.0)
        key = collection_speed.adapter_key(*best)
        ratio = _over(collection, key)
        line = _ratio_line(f"(3) / (1), {best[0]} games, {best[1]} process{'es' if best[1] > 1 else ''}",
                           ratio, ".2f", ">= 0.50", ratio is not None and ratio >= 0.50)
        if best[1] > 1:
            pair = _num(_over(collection, key, "game_pair"), ".2f")
            line += f"; against (1b), two cores' worth of the bare game: {pair}"
        lines.append(line)
    return lines


def render_markdown(results: dict, machine: dict, *, profile: str, command: str, date: str) -> str:
    """The suite's figures as Markdown. A figure a benchmark no longer returns shows as n/a."""
    world, game, collection, updates = results["world"], results["game"], results["collection"], results["update"]
    w, c = world.get, collection.get
    lines = [
        "# Speed suite",
        "",
        f"- Date: {date}; command: `{command}` (profile `{profile}`"
        + (", tiny sizes: noisy figures" if profile == "quick" else "") + ").",
        f"- Machine: {machine['cores']} cores ({machine['processor'] or 'unknown CPU'}), {machine['platform']}, "
        f"Python {machine['python']}, torch {machine['torch']} on {machine['torch_threads']} thread(s).",
        "- Each benchmark ran from this process, one after another (the paired game and the games of a "
        "multi-process collection in child processes); rates are medians over repeats.",
        "",
        f"## World (`python -m benchmarks.speed.world_speed`, {results['seconds']['world']:.1f} s)",
        "",
        "| mode | steps/s |",
        "|---|---:|",
        f"| (a) physics alone | {_num(w('physics'))} |",
        f"| (b) world + state + analytic map | {_num(w('analytic'))} |",
        f"| (c) world + state + camera map (`p.getCameraImage`, 75 x 75) | {_num(w('camera'))} |",
        "",
        _ratio_line("(b) / (a)", w("analytic_over_physics"), ".2f", ">= 0.80",
                    w("analytic_over_physics") is not None and w("analytic_over_physics") >= 0.80),
        _ratio_line("(b) / (c)", w("analytic_over_camera"), ".1f", ">= 5",
                    w("analytic_over_camera") is not None and w("analytic_over_camera") >= 5),
        "",
        f"## Game (`python -m benchmarks.speed.game_speed`, CPU time, {results['seconds']['game']:.1f} s)",
        "",
        f"Median of {game.get('repeats')} x {game.get('steps')} steps, random actions.",
        "",
        "| run | steps/s | us/step |",
        "|---|---:|---:|",
        f"| world (step + state + occupancy) | {_num(game.get('world_steps_per_s'))} "
        f"| {_num(game.get('world_us_per_step'), '.1f')} |",
        f"| game (observe + step) | {_num(game.get('game_turns_per_s'))} "
        f"| {_num(game.get('game_us_per_turn'), '.1f')} |",
        "",
        _ratio_line("game overhead over the world", game.get("overhead"), "+.1%", "<= +15%",
                    game.get("overhead") is not None and game.get("overhead") <= 0.15),
        "",
        f"## Collection (`python -m benchmarks.speed.collection_speed`, {results['seconds']['collection']:.1f} s)",
        "",
        "| collection | env steps/s | / (1) |",
        "|---|---:|---:|",
        f"| (1) raw game, random actions | {_num(c('game'))} | 1.00 |",
        *_collection_rows(collection),
        "",
        *_collection_goal(collection),
        "",
        f"## TD3 update (`python -m benchmarks.speed.update_speed`, {results['seconds']['update']:.1f} s)",
        "",
        "| preset | batch | group | trainer (ms) | TorchRL `TD3Loss` path (ms) | minimal PyTorch (ms) "
        "| trainer / minimal (goal: at most 1.5) |",
        "|---|---:|---|---:|---:|---:|---:|",
    ]
    for u in updates:
        torchrl_ms = 1000 * u["torchrl_s"] if "torchrl_s" in u else None
        lines.append(f"| {u.get('preset')} | {u.get('batch_size')} | {u.get('group')} "
                     f"| {_num(1000 * u['trainer_s'], '.2f')} | {_num(torchrl_ms, '.2f')} "
                     f"| {_num(1000 * u['minimal_s'], '.2f')} | {_num(u.get('trainer_over_minimal'), '.2f')} |")
    lines += ["", "Medians over repeats of the mean time of consecutive gradient steps on buffers the preset's own "
                  "collection filled (critic every step, actor, BC and target update every 2nd)."]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = argparse.ArgumentParser(prog="python -m benchmarks.speed.speed_suite", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default=str(DEFAULT_OUT), help=f"Markdown file (default: {DEFAULT_OUT})")
    parser.add_argument("--quick", action="store_true", help="tiny sizes, to check that the suite runs")
    args = parser.parse_args(argv)
    profile = "quick" if args.quick else "full"
    results = run_suite(PROFILES[profile])
    text = render_markdown(results, machine_info(), profile=profile,
                           command=shlex.join(["python", "-m", "benchmarks.speed.speed_suite", *argv]),
                           date=datetime.datetime.now().isoformat(timespec="minutes"))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out, text.encode("utf-8"))
    print(text)
    print(f"written to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
