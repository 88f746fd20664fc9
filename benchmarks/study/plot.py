"""Figures and summary table of a sweep, from its runs' ``metrics.csv`` files (means over seeds;
the teacher-count study's IQMs and claims are ``benchmarks.study.summary``'s).

    python -m benchmarks.study.plot runs/sweep --out benchmarks/results/study/NAME --collect
    python -m benchmarks.study.plot benchmarks/results/study/NAME   # again, from the collected CSVs alone

Reads ``RESULTS_DIR/<preset>/seed<k>/metrics.csv`` (a sweep folder) or, when there are none,
``RESULTS_DIR/runs/<preset>-seed<k>.csv`` (a collected results folder), and writes to ``--out``
(default: RESULTS_DIR):

- ``fig3_success.png``: success rate on the held-out goals against env steps (the paper's
  Figure 3), ``fig4_student_reward.png``: the student's adversarial reward over its last 100
  trials (Figure 4), ``racetrack_success.png``, ``fig6_no_bc_vs_1_teacher.png`` (Figure 6). Each
  curve is the mean over seeds with a 95% stratified-bootstrap band (rliable); every run is held step-wise
  at its last evaluation on a common env-step grid that ends where the condition's shortest run
  ends (``benchmarks.study.stats.step_interpolate``).
- ``summary.md``: per condition, the seeds, the final held-out and racetrack success (the last
  evaluation of each run; mean and 95% stratified-bootstrap CI over seeds), env steps, episodes and wall
  time, under the sweep's command, overrides and budget (from ``sweep.json``), and a sentence on
  whether the 1/2/4-teacher conditions separated from the no-curriculum baseline.

``--collect`` copies each run's ``metrics.csv`` to ``OUT/runs/<preset>-seed<k>.csv`` and the
sweep's ``sweep.json`` to ``OUT``, so a results folder carries the data without checkpoints.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from amtc.runs.run_dir import METRICS_FILE, atomic_write_bytes
from benchmarks.study.conditions import PAPER_PRESETS, STUDY_CONDITIONS
from benchmarks.study.figures import draw_bands, print_written
from benchmarks.study.intervals import CONFIDENCE, RESAMPLES, Estimate, band, interval
from benchmarks.study.stats import read_metrics, step_interpolate
from benchmarks.study.sweep import SWEEP_FILE

BASELINE = "no-curriculum"
TEACHER_CONDITIONS = ("1-teacher", "2-teacher", "4-teacher", "1x4", "2x2", "4x1")
KNOWN_ORDER = tuple(dict.fromkeys([*PAPER_PRESETS, *(c.name for c in STUDY_CONDITIONS)]))
"""The order conditions are listed in: the paper presets', then the study's, then others by name."""
RUNS_DIR = "runs"
SUMMARY_FILE = "summary.md"
GRID_POINTS = 100

_RUN_FOLDER = re.compile(r"^seed(\d+)$")
_RUN_CSV = re.compile(r"^(.+)-seed(\d+)\.csv$")


@dataclass(frozen=True)
class Run:
    preset: str
    seed: int
    source: Path
    metrics: dict[str, np.ndarray]

    def last(self, column: str) -> float:
        values = self.metrics.get(column)
        return float(values[-1]) if values is not None and values.size else float("nan")


@dataclass(frozen=True)
class Figure:
    file: str
    column: str
    ylabel: str
    title: str
    conditions: tuple[str, ...] | None = None
    """Only these conditions (None: all)."""
    ylim: tuple[float, float] | None = None


FIGURES = (
    Figure("fig3_success.png", "success_rate", "success rate, held-out goals",
           "Student success on held-out goals (Figure 3)", ylim=(-0.02, 1.02)),
    Figure("fig4_student_reward.png", "student_reward_last100", "student reward, mean of last 100 trials",
           "Student's adversarial reward (Figure 4)"),
    Figure("racetrack_success.png", "racetrack_success_rate", "success rate, racetrack",
           "Student success on the held-out racetrack", ylim=(-0.02, 1.02)),
    Figure("fig6_no_bc_vs_1_teacher.png", "success_rate", "success rate, held-out goals",
           "Behaviour cloning: no-BC against 1-teacher (Figure 6)", ("1-teacher", "no-bc"), ylim=(-0.02, 1.02)),
)


def find_runs(results_dir: str | Path) -> list[Run]:
    """The runs of a sweep folder, or else of a collected folder's ``runs/*.csv``; runs with
    no rows yet are left out."""
    results_dir = Path(results_dir)
    found = []
    for metrics in sorted(results_dir.glob(f"*/seed*/{METRICS_FILE}")):
        match = _RUN_FOLDER.match(metrics.parent.name)
        if match:
            found.append((metrics.parent.parent.name, int(match.group(1)), metrics))
    if not found:
        for csv_file in sorted((results_dir / RUNS_DIR).glob("*.csv")):
            match = _RUN_CSV.match(csv_file.name)
            if match:
                found.append((match.group(1), int(match.group(2)), csv_file))
    runs = [Run(preset, seed, path, read_metrics(path)) for preset, seed, path in found]
    return [run for run in runs if run.metrics and run.metrics["env_steps"].size]


def by_condition(runs: Sequence[Run]) -> dict[str, list[Run]]:
    """Runs grouped by condition, in ``KNOWN_ORDER``, then the others by name."""
    names = sorted({run.preset for run in runs},
                   key=lambda n: (KNOWN_ORDER.index(n) if n in KNOWN_ORDER else len(KNOWN_ORDER), n))
    return {name: sorted((r for r in runs if r.preset == name), key=lambda r: r.seed) for name in names}


def curve(runs: Sequence[Run], column: str, *, points: int = GRID_POINTS, resamples: int = RESAMPLES):
    """(grid, mean, low, high) of ``column`` over the runs, on env steps 0 .. the shortest run's end."""
    end = min(run.metrics["env_steps"][-1] for run in runs)
    grid = np.linspace(0.0, end, points)
    values = []
    for run in runs:
        steps = run.metrics["env_steps"]
        values.append(step_interpolate(steps, run.metrics.get(column, np.full(steps.shape, np.nan)), grid))
    return (grid, *band(values, "mean", resamples=resamples))


def plot_figure(conditions: dict[str, list[Run]], figure: Figure, path: Path, *, colours: dict[str, str],
                points: int = GRID_POINTS, resamples: int = RESAMPLES) -> Path:
    """One PNG: a mean line and a CI band per condition (a note when none has the column)."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    bands = []
    for name, runs in conditions.items():
        if figure.conditions is not None and name not in figure.conditions:
            continue
        grid, mean, low, high = curve(runs, figure.column, points=points, resamples=resamples)
        if not np.isnan(mean).all():
            bands.append((f"{name} (n={len(runs)})", colours[name], (grid, mean, low, high)))
    draw_bands(ax, bands, "no runs with this metric")
    ax.set_xlabel("environment steps (teachers' and student's)")
    ax.set_ylabel(figure.ylabel)
    if figure.ylim is not None:
        ax.set_ylim(*figure.ylim)
    ax.set_title(f"{figure.title}\nmean over seeds, {CONFIDENCE:.0%} stratified-bootstrap CI", fontsize=10)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def final_estimate(runs: Sequence[Run], column: str, *, resamples: int = RESAMPLES) -> Estimate:
    """Mean and CI over seeds of each run's last evaluation of ``column``."""
    return interval([run.last(column) for run in runs], "mean", resamples=resamples)


def _fmt(estimate: Estimate, digits: int = 2) -> str:
    if estimate.n == 0:
        return "n/a"
    return f"{estimate.value:.{digits}f} [{estimate.low:.{digits}f}, {estimate.high:.{digits}f}]"


def separation_text(finals: dict[str, Estimate]) -> str:
    """Plain sentences: did the 95% CIs of final held-out success of the teacher conditions
    overlap the no-curriculum baseline's?"""
    base = finals.get(BASELINE)
    compared = [(name, finals[name]) for name in TEACHER_CONDITIONS if name in finals and finals[name].n]
    if base is None or base.n == 0:
        return ("There are no no-curriculum runs, so whether the teacher conditions separated from "
                "the baseline cannot be judged.")
    if not compared:
        return "There are no 1/2/4-teacher runs to compare with the no-curriculum baseline."
    lines = []
    for name, estimate in compared:
        if estimate.overlaps(base):
            verdict = "the intervals overlap"
        else:
            verdict = f"no overlap, {'above' if estimate.value > base.value else 'below'} the baseline"
        lines.append(f"- {name} {_fmt(estimate)} against {BASELINE} {_fmt(base)}: {verdict}.")
    apart = [name for name, estimate in compared if not estimate.overlaps(base)]
    together = [name for name, estimate in compared if estimate.overlaps(base)]
    if not apart:
        verdict = (f"At this budget the conditions did not separate: the {CONFIDENCE:.0%} CI of final "
                   f"held-out success of {', '.join(together)} overlaps the no-curriculum baseline's.")
    elif not together:
        verdict = (f"At this budget the conditions separated: the {CONFIDENCE:.0%} CIs of final held-out "
                   f"success of {', '.join(apart)} do not overlap the no-curriculum baseline's.")
    else:
        verdict = (f"At this budget the conditions separated only in part: the {CONFIDENCE:.0%} CI of "
                   f"final held-out success of {', '.join(apart)} does not overlap the no-curriculum "
                   f"baseline's, that of {', '.join(together)} does.")
    text = "\n".join([verdict, "", *lines])
    if any(e.n < 2 for _, e in [*compared, (BASELINE, base)]):
        text += "\n\nA condition with fewer than 2 seeds has a zero-width interval: this comparison means little."
    return text


def _record_lines(record: dict | None) -> list[str]:
    if record is None:
        return ["No `sweep.json` was found: the command, overrides and budget are not recorded here.", ""]
    commands = list(dict.fromkeys(record.get("commands", [])))
    overrides = record.get("overrides", [])
    lines = ["Command" + ("s" if len(commands) > 1 else "") + " (run from the repository root):", ""]
    lines += [f"    {command}" for command in commands]
    if record.get("env_steps") is None:
        budget = "- Budget: each run's config's episodes (no env-step budget)."
    else:
        budget = (f"- Budget: {record['env_steps']:,} environment steps per run, teachers' and student's steps "
                  f"together, the same for every condition (episodes reached are in the table).")
    lines += [
        "",
        budget,
        f"- Base preset `{record.get('base') or 'none: whole presets'}`; overrides applied to every condition: "
        + (" ".join(f"`{o}`" for o in overrides) if overrides else "none") + ".",
        "- The sweep also sets, per run: `seed=K`, `threads=1`, `log.progress_bar=false` (and, with a "
        "budget, `env_steps=BUDGET episodes=BUDGET`, so the budget is what stops every run).",
    ]
    if record.get("git_commit"):
        lines.append(f"- Code: commit `{record['git_commit']}`.")
    if record.get("machine"):
        m = record["machine"]
        lines.append(f"- Machine: {m.get('cores')} cores, {m.get('platform')}, Python {m.get('python')}, "
                     f"torch {m.get('torch')}, {m.get('torch_threads_per_run')} torch thread per run; "
                     f"{record.get('jobs')} runs at a time.")
    return lines + [""]


def summary_markdown(conditions: dict[str, list[Run]], record: dict | None, *,
                     resamples: int = RESAMPLES) -> str:
    """The summary table and the separation sentence, as Markdown."""
    lines = ["# Sweep summary", ""] + _record_lines(record)
    lines += [
        f"Final = each run's last evaluation (the student without exploration noise); success is per "
        f"attempt. Mean over seeds [{CONFIDENCE:.0%} stratified-bootstrap CI (rliable), {resamples:,} resamples].",
        "",
        "| condition | seeds | final held-out success | final racetrack success | env steps (mean) "
        "| episodes (mean) | wall time (mean, minutes) |",
        "|---|---|---|---|---:|---:|---:|",
    ]
    finals = {}
    for name, runs in conditions.items():
        finals[name] = final_estimate(runs, "success_rate", resamples=resamples)
        track = final_estimate(runs, "racetrack_success_rate", resamples=resamples)
        seeds = ",".join(str(r.seed) for r in runs)
        steps = np.mean([r.last("env_steps") for r in runs])
        episodes = np.mean([r.last("episode") for r in runs])
        minutes = np.nanmean([r.last("wall_time") for r in runs]) / 60
        lines.append(f"| {name} | {len(runs)} ({seeds}) | {_fmt(finals[name])} | {_fmt(track)} "
                     f"| {steps:,.0f} | {episodes:,.1f} | {minutes:.1f} |")
    lines.append("")
    if record is not None and record.get("env_steps") is not None:
        short = [f"{r.preset} seed {r.seed}" for runs in conditions.values() for r in runs
                 if r.last("env_steps") < record["env_steps"]]
        if short:
            lines += [f"Not yet at the budget (an unfinished sweep): {', '.join(short)}.", ""]
    lines += ["## Did the conditions separate?", "", separation_text(finals), "",
              "## Figures", ""]
    lines += [f"- `{figure.file}`: {figure.title}." for figure in FIGURES]
    return "\n".join(lines) + "\n"


def read_record(*folders: Path) -> dict | None:
    for folder in folders:
        path = Path(folder) / SWEEP_FILE
        if path.is_file():
            return json.loads(path.read_text(encoding="utf-8"))
    return None


def collect(runs: Sequence[Run], results_dir: Path, out: Path) -> list[Path]:
    """Copy each run's metrics to ``OUT/runs/<preset>-seed<k>.csv`` (other CSVs there, left by an
    earlier collection, are removed) and ``sweep.json`` to ``OUT``."""
    folder = Path(out) / RUNS_DIR
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for run in runs:
        target = folder / f"{run.preset}-seed{run.seed}.csv"
        if not (target.exists() and target.samefile(run.source)):
            shutil.copyfile(run.source, target)
        written.append(target)
    for stale in folder.glob("*.csv"):
        if stale not in written:
            stale.unlink()
    source, target = Path(results_dir) / SWEEP_FILE, Path(out) / SWEEP_FILE
    if source.is_file() and not (target.exists() and target.samefile(source)):
        shutil.copyfile(source, target)
    return written


def make_report(results_dir: str | Path, out: str | Path | None = None, *, collect_runs: bool = False,
                points: int = GRID_POINTS, resamples: int = RESAMPLES) -> list[Path]:
    """Write the figures and ``summary.md`` (and, with ``collect_runs``, the CSVs); return the paths."""
    results_dir = Path(results_dir)
    out = results_dir if out is None else Path(out)
    runs = find_runs(results_dir)
    if not runs:
        raise FileNotFoundError(f"no runs with metrics under {results_dir} (looked for "
                                f"<preset>/seed<k>/{METRICS_FILE} and {RUNS_DIR}/<preset>-seed<k>.csv)")
    out.mkdir(parents=True, exist_ok=True)
    written = collect(runs, results_dir, out) if collect_runs else []
    conditions = by_condition(runs)
    palette = plt.get_cmap("tab10").colors
    names = dict.fromkeys([*KNOWN_ORDER, *conditions])
    colours = {name: palette[i % len(palette)] for i, name in enumerate(names) if name in conditions}
    for figure in FIGURES:
        written.append(plot_figure(conditions, figure, out / figure.file, colours=colours,
                                   points=points, resamples=resamples))
    summary = summary_markdown(conditions, read_record(results_dir, out), resamples=resamples)
    atomic_write_bytes(out / SUMMARY_FILE, summary.encode("utf-8"))
    written.append(out / SUMMARY_FILE)
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.study.plot", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("results_dir", help="a sweep folder or a collected results folder")
    parser.add_argument("--out", default=None, help="where the figures and summary go (default: RESULTS_DIR)")
    parser.add_argument("--collect", action="store_true", help="also copy the runs' CSVs and sweep.json to OUT")
    parser.add_argument("--points", type=int, default=GRID_POINTS, help="env-step grid points of each curve")
    parser.add_argument("--resamples", type=int, default=RESAMPLES, help="bootstrap resamples")
    args = parser.parse_args(argv)
    return print_written(lambda: make_report(args.results_dir, args.out, collect_runs=args.collect,
                                             points=args.points, resamples=args.resamples), (FileNotFoundError,))


if __name__ == "__main__":
    sys.exit(main())
