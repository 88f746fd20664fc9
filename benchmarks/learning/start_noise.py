"""Imperfect resets: the default student's held-out success against ``game.start_noise``.

    python -m benchmarks.study.sweep --out runs/start_noise --conditions 1x4 --vary game.start_noise=0.1,0.25,0.5 \\
        --seeds 0-2 --jobs 2 --results benchmarks/results/learning/start_noise    # the runs (about 55 min on 2 cores)
    python -m benchmarks.learning.start_noise                                     # the table and figure

With ``start_noise`` e > 0 the student starts each attempt up to e m and e rad away from where
the teacher started (the game's docstring), as a robot reset to "the same" pose never quite is.
The evaluations do not move the start: they measure what a student trained under imperfect
resets can do from the exact one. Noise 0 is the study's ``1x4`` runs of part A
(``benchmarks/results/study/arena``): the default preset, the same seeds, and metrics rows
identical to the current trainer's for the same seed (checked against the learning-speed runs).

Writes ``start_noise.md`` and ``start_noise.png`` beside the runs; reads only finished runs and
names the missing ones.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

import numpy as np

from amtc.runs.files import atomic_write_bytes
from benchmarks.study.conditions import study_condition, varied
from benchmarks.study.runs import REPO
from benchmarks.study.study_folder import COLUMNS, StudyRun, read_study
from benchmarks.study.summary import LAST
from benchmarks.study.sweep import parse_seeds

RESULTS = REPO / "benchmarks/results/learning/start_noise"
EXACT_RESETS = REPO / "benchmarks/results/study/arena"
"""Noise 0: part A's runs of the default (condition ``1x4``)."""
NOISE = (0.0, 0.1, 0.25, 0.5)
MEASURES = {"held-out": COLUMNS.held_out, "test": COLUMNS.test, "held-out racetrack": COLUMNS.racetrack}


def condition(noise: float) -> str:
    """The sweep's folder name for a noise level: ``1x4``, else its ``--vary game.start_noise=...`` name."""
    default = study_condition("1x4")
    return default.name if noise == 0 else varied([default], f"game.start_noise={noise:g}")[0].name


def read_runs(results: Path, seeds: list[int], exact: Path = EXACT_RESETS
              ) -> tuple[dict[float, list[StudyRun]], list[str]]:
    """The finished runs of ``seeds`` at each noise level (noise 0 from ``exact``) and what is
    missing; a run whose config has another noise than its folder says is an error."""
    runs, missing = {}, []
    for noise in NOISE:
        folder = exact if noise == 0 else results
        study = read_study(folder, [condition(noise)], seeds)
        runs[noise] = [run for run in study.runs[condition(noise)] if run.seed in seeds]
        for run in runs[noise]:
            if run.config.game.start_noise != noise:
                raise ValueError(f"{folder / condition(noise)}/seed{run.seed} ran start_noise "
                                 f"{run.config.game.start_noise}, expected {noise}")
        missing += [f"{name} seed {seed} ({'unfinished' if (name, seed) in study.unfinished else 'missing'})"
                    for name, seed in study.missing + study.unfinished if seed in seeds]
    return runs, missing


def final_scores(runs: list[StudyRun], column: str) -> list[float]:
    """Each run's figure: the mean of its last :data:`LAST` evaluations of ``column``."""
    return [run.final(column, COLUMNS.episodes, window=LAST) for run in runs]


def table(runs: dict[float, list[StudyRun]]) -> str:
    header = ["start noise (m, rad)", "seeds"]
    for measure in MEASURES:
        header += [f"{measure}: each seed", f"{measure}: median"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for noise, chosen in runs.items():
        cells = [f"{noise:g}", " ".join(str(run.seed) for run in chosen) or "-"]
        for column in MEASURES.values():
            finals = final_scores(chosen, column)
            cells += [" / ".join(f"{value:.2f}" for value in finals) or "-",
                      f"{statistics.median(finals):.2f}" if finals else "-"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def draw(path: Path, runs: dict[float, list[StudyRun]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (final_ax, curve_ax) = plt.subplots(1, 2, figsize=(11, 4))
    levels = [noise for noise, chosen in runs.items() if chosen]
    for label, column in MEASURES.items():
        finals = [final_scores(runs[noise], column) for noise in levels]
        line, = final_ax.plot(levels, [statistics.median(values) for values in finals], marker="o", label=label)
        for noise, values in zip(levels, finals):
            final_ax.scatter([noise] * len(values), values, color=line.get_color(), alpha=0.35, s=14)
    final_ax.set(xlabel="start noise (m and rad)", ylabel=f"success, mean of the last {LAST} evaluations",
                 ylim=(0, 1), title="end of training: median (line) and each seed (dots)")
    final_ax.legend()
    for noise, chosen in runs.items():
        if not chosen:
            continue
        episodes = chosen[0].column(COLUMNS.episodes)
        curves = [np.interp(episodes, run.column(COLUMNS.episodes), run.column(COLUMNS.held_out)) for run in chosen]
        curve_ax.plot(episodes, np.median(curves, axis=0), label=f"noise {noise:g} ({len(chosen)} seeds)")
    curve_ax.set(xlabel="episode", ylabel="held-out success (median over seeds)", ylim=(0, 1),
                 title="held-out success while training")
    curve_ax.legend()
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.learning.start_noise", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--results", type=Path, default=RESULTS, help=f"the sweep's --results (default: {RESULTS})")
    parser.add_argument("--exact-resets", type=Path, default=EXACT_RESETS,
                        help=f"the folder whose 1x4 runs are noise 0 (default: {EXACT_RESETS})")
    parser.add_argument("--seeds", default="0-2", help="seeds (default: 0-2)")
    args = parser.parse_args(argv)
    try:
        runs, missing = read_runs(args.results, parse_seeds(args.seeds), args.exact_resets)
    except (ValueError, FileNotFoundError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    text = ["# The default student against imperfect resets (`game.start_noise`)\n",
            f"Final success of each run (the mean of its last {LAST} evaluations, every 40 episodes), "
            f"trained with the student's start moved up to the noise in m and in rad from the teacher's; "
            f"evaluated from exact starts. Noise 0: the study's part A `1x4` runs.\n",
            table(runs), ""]
    if missing:
        text.append("Not yet in: " + ", ".join(missing) + ".\n")
    args.results.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(args.results / "start_noise.md", "\n".join(text).encode("utf-8"))
    if any(runs[noise] for noise in NOISE if noise > 0):
        draw(args.results / "start_noise.png", runs)
    print("\n".join(text))
    print(f"wrote {args.results / 'start_noise.md'}")
    return 0 if not missing else 1


if __name__ == "__main__":
    sys.exit(main())
