"""The study's summary: per-condition IQMs, probabilities of improvement and each claim answered,
from the committed runs alone, with its figures beside it.

    python -m benchmarks.study.summary                                  # benchmarks/results/study/arena
    python -m benchmarks.study.summary --base cpu-random                # benchmarks/results/study/random
    python -m benchmarks.study.summary runs/study/arena --out /tmp/look  # a sweep folder, elsewhere

Reads ``FOLDER/CONDITION/seedK/`` (``benchmarks.study.study_folder``), and writes
``summary.md`` and the figures (``benchmarks.study.figures``) to ``--out`` (default: FOLDER).
Only finished runs count; the missing and unfinished ones are named, and a claim whose conditions
lack seeds is *not yet decidable*. Claims are answered by the rule fixed in
``benchmarks.study.claims``, on the test set, each comparison on the axis
``benchmarks.study.evidence`` fixes. Every bootstrap has a fixed seed, so the same runs give the
same file. Runs from commits whose trainer code differs, or from a dirty tree, are refused
(exit 2, naming them) unless ``--allow-mixed-code``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import statistics
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from amtc.envs.rules import has_teachers
from amtc.runs.files import UserError, atomic_write_bytes
from benchmarks.study.claims import (
    BESIDE,
    REWARD,
    SUCCESS_MEASURES,
    Claim,
    claims_for,
    reward_pairs,
    success_pairs,
    verdict,
)
from benchmarks.study.committed import trainer_fingerprint
from benchmarks.study.conditions import (
    DEFAULT_BASE,
    STUDY_RESULTS,
    base_conditions,
    study_command,
    study_condition,
    study_results,
)
from benchmarks.study.evidence import ENV_STEPS, EPISODES, Evidence, compare, deciding_axis, scores
from benchmarks.study.figures import (
    ALL_CONDITIONS_FILE,
    CURVE_RESAMPLES,
    REWARD_FILE,
    Curves,
    claim_file,
    draw_all,
    print_written,
)
from benchmarks.study.intervals import CONFIDENCE, RESAMPLES, Estimate, interval
from benchmarks.study.runs import REPO
from benchmarks.study.study_folder import COLUMNS, Columns, Study, StudyRun, read_study
from benchmarks.study.sweep import DEFAULT_SEEDS, parse_seeds
from benchmarks.study.sweep_errors import SweepError

SUMMARY_FILE = "summary.md"
LAST = 5
"""The evaluations of a run's end averaged for the steadier figure."""
EARLY = {DEFAULT_BASE: 0.7, "cpu-random": 0.5}
"""The test success whose first arrival the learning-speed table reports, per base: a description
chosen after the curves were seen (part A's teachers' runs rise sooner; part B's runs end near
0.55, so 0.7 is never reached there), so it decides no claim."""

NAMES = {"test": "test", "test_racetrack": "test racetrack", "held_out": "held-out", "racetrack": "held-out racetrack",
         REWARD: "student reward"}


def early(base: str) -> float:
    """The base's :data:`EARLY` threshold (the default base's for a base without one)."""
    return EARLY.get(base, EARLY[DEFAULT_BASE])


class SummaryError(UserError):
    """The runs cannot be summarised as asked (mixed code, a bad option)."""


@dataclasses.dataclass(frozen=True)
class Options:
    """What the summary computes with (the command line's options)."""

    base: str = DEFAULT_BASE
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    min_seeds: int | None = None
    """Seeds every compared condition needs for a claim to be decided (None: all of ``seeds``)."""
    columns: Columns = COLUMNS
    resamples: int = RESAMPLES
    curve_resamples: int = CURVE_RESAMPLES
    allow_mixed_code: bool = False
    figures: bool = True

    @property
    def needed(self) -> int:
        return len(self.seeds) if self.min_seeds is None else self.min_seeds


DEFAULT_OPTIONS = Options()


def fmt(estimate: Estimate, digits: int = 2) -> str:
    if estimate.n == 0:
        return "n/a"
    return f"{estimate.value:.{digits}f} [{estimate.low:.{digits}f}, {estimate.high:.{digits}f}]"


def _fingerprint(commit: str, runs: Sequence[StudyRun]) -> str | None:
    """The trainer fingerprint of ``commit``: from git when this repository has the commit, else
    the one its runs kept in ``command.txt`` (None when neither can say)."""
    return trainer_fingerprint(commit) or next((run.source.trainer for run in runs if run.source.trainer), None)


def code_lines(study: Study, allow_mixed: bool) -> list[str]:
    """The commits the runs name; a ``SummaryError`` when their trainer code differs, cannot be
    compared (a commit this repository lacks, whose run kept no fingerprint) or a run names no
    clean commit, unless ``allow_mixed``."""
    runs = [run for runs in study.runs.values() for run in runs]
    commits: dict[str | None, list[StudyRun]] = {}
    for run in runs:
        commits.setdefault(run.source.commit, []).append(run)
    lines = [f"- commit `{commit or 'unknown'}`: {len(group)} runs"
             + (f", {sum(r.source.dirty is not False for r in group)} of them from a tree with uncommitted "
                f"trainer changes (or unknown)" if any(r.source.dirty is not False for r in group) else "")
             for commit, group in commits.items()]
    fingerprints = {commit: _fingerprint(commit, group) for commit, group in commits.items() if commit is not None}
    problems = []
    if None in commits or any(run.source.dirty is not False for run in runs):
        problems.append("some runs name no commit, or ran on a tree with uncommitted trainer changes")
    unknown = [commit for commit, fingerprint in fingerprints.items() if fingerprint is None]
    if unknown:
        problems.append(f"some runs name commits this repository does not have ({', '.join(c[:12] for c in unknown)}) "
                        "and keep no fingerprint of their trainer code, so it cannot be compared")
    if len({fingerprint for fingerprint in fingerprints.values() if fingerprint is not None}) > 1:
        problems.append("the runs come from commits whose trainer code (amtc/, configs/, pyproject.toml) differs")
    if problems and not allow_mixed:
        raise SummaryError("; ".join(problems) + ":\n" + "\n".join(lines)
                           + "\nrerun those runs on one commit, or pass --allow-mixed-code")
    if problems:
        lines.append(f"- **Mixed code, allowed by --allow-mixed-code**: {'; '.join(problems)}.")
    return lines or ["- no finished runs yet"]


def condition_table(study: Study, names: Sequence[str], options: Options) -> list[str]:
    """Per condition: IQM [CI] of final and last-five success, wall time and env steps medians."""
    columns = options.columns
    lines = ["| condition | seeds | test | test racetrack | held-out | held-out racetrack | "
             f"test, last {LAST} | held-out, last {LAST} | wall time (median, min) | env steps (median) |",
             "|---|---|---|---|---|---|---|---|---:|---:|"]
    for name in names:
        runs = study.runs[name]
        cells = [fmt(interval(scores(study, name, measure, EPISODES, None, columns), resamples=options.resamples))
                 for measure in SUCCESS_MEASURES]
        cells += [fmt(interval(scores(study, name, measure, EPISODES, None, columns, window=LAST),
                               resamples=options.resamples)) for measure in ("test", "held_out")]
        wall = _median([run.end(columns.wall_time) for run in runs]) / 60
        steps = _median([run.end(columns.env_steps) for run in runs])
        seeds = ",".join(str(seed) for seed in study.seeds(name)) or "-"
        lines.append(f"| {name} | {len(runs)} ({seeds}) | {' | '.join(cells)} | {wall:.1f} | {steps:,.0f} |")
    return lines


def arrival_table(study: Study, names: Sequence[str], options: Options) -> list[str]:
    """Per condition: where each run's test success first reached the base's :data:`EARLY`, in
    env steps and episodes (medians, and every seed's), and how many runs never did."""
    columns, threshold = options.columns, early(options.base)
    lines = [f"| condition | env steps to {threshold} (median) | episodes to {threshold} (median) "
             "| env steps, each seed | never reached |", "|---|---:|---:|---|---:|"]
    for name in names:
        runs = study.runs[name]
        steps = [run.first_reaching(columns.test, threshold, columns.env_steps) for run in runs]
        episodes = [run.first_reaching(columns.test, threshold, columns.episodes) for run in runs]
        never = sum(math.isinf(value) for value in steps)
        each = ", ".join(_arrival(value) for value in steps) or "-"
        lines.append(f"| {name} | {_arrival(_median(steps))} | {_arrival(_median(episodes))} "
                     f"| {each} | {never} |")
    return lines


def _median(values: Sequence[float]) -> float:
    """The median, NaN without values (a condition with no finished run)."""
    return statistics.median(values) if values else math.nan


def _arrival(value: float) -> str:
    """A place on an axis: 'never' for inf (the median run never arrived), '-' for NaN (no runs)."""
    return "never" if math.isinf(value) else "-" if math.isnan(value) else f"{value:,.0f}"


def _evaluation_every(study: Study) -> str:
    """The runs' ``eval.every_episodes``: one number, or each distinct one."""
    values = sorted({run.config.eval.every_episodes for runs in study.runs.values() for run in runs})
    return "/".join(map(str, values)) or "-"


def where(evidence: Evidence) -> str:
    if evidence.axis == EPISODES:
        return "at each run's end (equal episodes)"
    if evidence.at is None:
        return f"over the {evidence.axis}"
    return f"at {evidence.at:,.0f} env steps"


class Comparisons:
    """Every probability of improvement of the summary, computed once."""

    def __init__(self, study: Study, teachers: dict[str, bool], options: Options):
        self.study, self.teachers, self.options = study, teachers, options
        self._cache: dict[tuple[str, str, str, str], Evidence] = {}

    def axis(self, better: str, worse: str, measure: str) -> str:
        return EPISODES if measure == REWARD else deciding_axis(better, worse, self.teachers)

    def get(self, better: str, worse: str, measure: str, axis: str | None = None) -> Evidence:
        axis = axis or self.axis(better, worse, measure)
        key = (better, worse, measure, axis)
        if key not in self._cache:
            self._cache[key] = compare(self.study, better, worse, measure, axis, self.options.columns,
                                       resamples=self.options.resamples)
        return self._cache[key]

    def enough(self, better: str, worse: str) -> bool:
        return min(len(self.study.runs.get(name, [])) for name in (better, worse)) >= self.options.needed


def improvement_table(comparisons: Comparisons, names: Sequence[str]) -> list[str]:
    lines = ["| X over Y | compared | test | test racetrack | held-out | held-out racetrack | "
             "test, on the other axis |", "|---|---|---|---|---|---|---|"]
    for better, worse in success_pairs(names):
        cells = [comparisons.get(better, worse, measure) for measure in SUCCESS_MEASURES]
        other = ENV_STEPS if cells[0].axis == EPISODES else EPISODES
        crossed = comparisons.get(better, worse, "test", other)
        lines.append(f"| {better} over {worse} | {where(cells[0])} | "
                     + " | ".join(fmt(cell.estimate) for cell in cells)
                     + f" | {fmt(crossed.estimate)}, {where(crossed)} |")
    pairs = reward_pairs(names)
    if pairs:
        lines += ["", "The student's adversarial reward (its mean over all of a run's evaluations; C4: a harder game "
                  "gives the student less):", "", "| X over Y | P(X's student reward > Y's) |", "|---|---|"]
        lines += [f"| {better} over {worse} | {fmt(comparisons.get(better, worse, REWARD).estimate)} |"
                  for better, worse in pairs]
    return lines


def harder_set(study: Study, comparisons: Comparisons, names: Sequence[str], options: Options) -> list[str]:
    """The harder set (the base's ``eval.hard_*``, evaluated once, at each run's end): IQM [CI] per
    condition and P(X > Y) for every pair, all at each run's end; empty when no run has it. It
    decides no claim (the claims were fixed on the test set); it shows whether a ceiling on the
    test goals hides a difference."""
    column = options.columns.hard
    runs = [run for name in names for run in study.runs[name]]
    if not any((~np.isnan(run.column(column))).any() for run in runs):
        return []
    sets = sorted({(run.config.eval.hard_min_distance, run.config.eval.hard_max_distance,
                    run.config.eval.hard_max_steps, run.config.eval.hard_goals) for run in runs})
    described = "; ".join(f"{goals} goals {low:g}-{high:g} m away, {steps} steps an attempt"
                          for low, high, steps, goals in sets)
    lines = ["## The harder set (descriptive)", "",
             f"One evaluation at each run's end on a harder set ({described}, fresh layouts): whether a "
             "ceiling on the test goals hides a difference. It decides no claim. IQM [CI] per condition, and "
             "P(X > Y) at each run's end (equal episodes, for every pair).", "",
             "| condition | seeds | harder set |", "|---|---|---|"]
    for name in names:
        estimate = interval(scores(study, name, "hard", EPISODES, None, options.columns), resamples=options.resamples)
        lines.append(f"| {name} | {len(study.runs[name])} | {fmt(estimate)} |")
    lines += ["", "| X over Y | P(X > Y), harder set |", "|---|---|"]
    lines += [f"| {better} over {worse} | {fmt(comparisons.get(better, worse, 'hard', EPISODES).estimate)} |"
              for better, worse in success_pairs(names)]
    return lines + [""]


def claim_row(claim: Claim, comparisons: Comparisons) -> tuple[str, str]:
    """(the table row, the answer) of one claim."""
    outcomes, deciding, beside = [], [], []
    for comparison in claim.comparisons:
        evidence = comparisons.get(comparison.better, comparison.worse, comparison.measure)
        outcome = comparison.outcome(evidence.estimate, comparisons.enough(comparison.better, comparison.worse))
        outcomes.append(outcome)
        deciding.append(f"{comparison.describe()}: P = {fmt(evidence.estimate)}, {where(evidence)}: {outcome}")
        if comparison.measure in BESIDE:
            held = comparisons.get(comparison.better, comparison.worse, BESIDE[comparison.measure])
            beside.append(f"{comparison.better} over {comparison.worse} ({NAMES[BESIDE[comparison.measure]]}): "
                          f"{fmt(held.estimate)}")
    answer = verdict(outcomes)
    row = (f"| {claim.key} | {claim.statement} | **{answer}** | {'<br>'.join(deciding)} | "
           f"{'<br>'.join(beside) or '-'} | [figure]({claim_file(claim)}) |")
    return row, answer


def run_list(pairs: Sequence[tuple[str, int]]) -> str:
    return ", ".join(f"{name} seed {seed}" for name, seed in pairs)


def summary_markdown(study: Study, names: Sequence[str], teachers: dict[str, bool], options: Options,
                     code: Sequence[str], folder: Path) -> str:
    comparisons = Comparisons(study, teachers, options)
    expected = len(names) * len(options.seeds)
    found = sum(len(runs) for runs in study.runs.values())
    where_run = {DEFAULT_BASE: " (the empty arena)", "cpu-random": " (the random layout)"}.get(options.base, "")
    lines = [f"# The teacher-count study: base preset `{options.base}`{where_run}", "",
             f"Made by `python -m benchmarks.study.summary {folder}` from the committed runs alone; regenerate it "
             f"rather than edit it. The whole study: `{study_command(options.base)}` (it skips the committed "
             "runs), then the summary command.", "",
             "## Runs and code", "",
             f"{found} finished runs of the {expected} planned ({len(names)} conditions x seeds "
             f"{','.join(map(str, options.seeds))}).", ""]
    gaps = [f"- Missing (not committed yet): {run_list(study.missing)}." if study.missing else "",
            f"- Unfinished (short of their episodes; left out): {run_list(study.unfinished)}."
            if study.unfinished else "",
            f"- Other folders here, not in this summary: {', '.join(study.others)}." if study.others else ""]
    if any(gaps):
        lines += [gap for gap in gaps if gap] + [""]
    lines += ["Code the runs ran (their `command.txt`):", "", *code, "",
              "## Conditions", "", "| condition | what it is | overrides of the base |", "|---|---|---|"]
    lines += [f"| {c.name} | {c.about} | {' '.join(f'`{o}`' for o in c.overrides) or '-'} |"
              for c in map(study_condition, names)]
    lines += ["", "## Per condition", "",
              f"IQM over seeds [{CONFIDENCE:.0%} stratified-bootstrap CI, rliable, {options.resamples:,} resamples] "
              f"of each run's final evaluation (at the base's episodes) and of the mean of its last {LAST} "
              "evaluations. Test sets decide; held-out sets chose the base's settings and are reported beside.", "",
              *condition_table(study, names, options), "",
              "## Probability of improvement", "",
              "P(X > Y): the chance that a run of X ends above a run of Y, ties counting half, with its "
              f"{CONFIDENCE:.0%} CI (rliable's stratified bootstrap, each side resampled on its own). Compared at "
              "equal env steps (teachers' included: each run's last evaluation at or before the env steps the "
              "shortest run of either condition reached) when one side has no teachers, else at equal episodes "
              "(each run's end).", "",
              *improvement_table(comparisons, names), "",
              *harder_set(study, comparisons, names, options),
              "## How soon each condition learns (descriptive)", "",
              f"Where each run's test success first reached {early(options.base)} (evaluations every "
              f"{_evaluation_every(study)} episodes), runs that never did counted as later than any that did. "
              "This table was added after the curves were seen, to describe them; it decides no claim.", "",
              *arrival_table(study, names, options), "",
              "## Claims", "",
              "The rule, fixed in `benchmarks/study/claims.py` before any run: a comparison X > Y holds when "
              "the CI of P(X > Y) lies wholly above 0.5 and fails when wholly below (one that expects X *no "
              "better* fails only when wholly above); a claim is supported when all its comparisons hold, "
              "refuted when any fails, inconclusive otherwise, and not yet decidable while a condition it "
              f"compares has fewer than {options.needed} finished seeds. Success claims are decided on the test "
              "set, the held-out figures beside them.", "",
              "| claim | statement | answer | deciding comparisons (test set) | held-out beside | curves |",
              "|---|---|---|---|---|---|"]
    for claim in claims_for(names):
        lines.append(claim_row(claim, comparisons)[0])
    lines += ["", "## Figures", "",
              f"- [`{ALL_CONDITIONS_FILE}`]({ALL_CONDITIONS_FILE}): every condition, test, test racetrack and "
              "held-out success against episodes and env steps.",
              f"- [`{REWARD_FILE}`]({REWARD_FILE}): the student's adversarial reward against episodes "
              "(the paper's Figure 4).",
              "- `curves_C1.png` ... `curves_Q3.png`: each claim's conditions and measures.", "",
              f"![every condition]({ALL_CONDITIONS_FILE})", ""]
    return "\n".join(lines) + "\n"


def make_summary(folder: str | Path, out: str | Path | None = None, names: Sequence[str] | None = None,
                 options: Options = DEFAULT_OPTIONS) -> list[Path]:
    """Write ``summary.md`` and the figures; return their paths."""
    folder = Path(folder)
    out = folder if out is None else Path(out)
    names = list(names or base_conditions(options.base))
    try:
        teachers = {name: has_teachers(study_condition(name).config(options.base).game.curriculum) for name in names}
    except KeyError as error:
        raise SummaryError(error.args[0]) from None
    study = read_study(folder, names, options.seeds, options.columns)
    code = code_lines(study, options.allow_mixed_code)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise SummaryError(f"cannot write {out}: {error.strerror or error}") from None
    claims = claims_for(names)
    curves = Curves(study, options.columns, resamples=options.curve_resamples)
    written = draw_all(out, curves, names, claims) if options.figures else []
    shown = folder.resolve().relative_to(REPO) if folder.resolve().is_relative_to(REPO) else folder
    text = summary_markdown(study, names, teachers, options, code, shown)
    atomic_write_bytes(out / SUMMARY_FILE, text.encode("utf-8"))
    return [*written, out / SUMMARY_FILE]


def parse_columns(pairs: Sequence[str]) -> Columns:
    """``ROLE=NAME`` pairs over the trainer's column names."""
    roles = {f.name for f in dataclasses.fields(Columns)}
    changes = {}
    for pair in pairs:
        role, _, name = pair.partition("=")
        if role not in roles or not name:
            raise SummaryError(f"--column {pair!r} must be ROLE=NAME with ROLE one of {', '.join(sorted(roles))}")
        changes[role] = name
    return dataclasses.replace(COLUMNS, **changes)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.study.summary", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folder", nargs="?", default=None,
                        help="the study's runs, FOLDER/CONDITION/seedK (default: the base's, "
                             f"{', '.join(f'{base}: {folder}' for base, folder in STUDY_RESULTS.items())})")
    parser.add_argument("--out", default=None, help="where summary.md and the figures go (default: FOLDER)")
    parser.add_argument("--base", default=DEFAULT_BASE,
                        help=f"the base preset of the conditions (default: {DEFAULT_BASE})")
    parser.add_argument("--conditions", nargs="+", default=None, metavar="NAME",
                        help="conditions (default: the base's study's)")
    parser.add_argument("--seeds", default=DEFAULT_SEEDS, help=f"the planned seeds (default: {DEFAULT_SEEDS})")
    parser.add_argument("--min-seeds", type=int, default=None,
                        help="finished seeds a compared condition needs to decide a claim (default: all planned)")
    parser.add_argument("--column", action="append", default=[], metavar="ROLE=NAME",
                        help="a metrics column by another name, e.g. test=test_success_rate (repeatable)")
    parser.add_argument("--resamples", type=int, default=RESAMPLES,
                        help=f"bootstrap resamples (default: {RESAMPLES:,})")
    parser.add_argument("--curve-resamples", type=int, default=CURVE_RESAMPLES,
                        help=f"bootstrap resamples of the figures' bands (default: {CURVE_RESAMPLES:,})")
    parser.add_argument("--allow-mixed-code", action="store_true",
                        help="summarise runs from commits whose trainer code differs, or from dirty trees")
    parser.add_argument("--no-figures", action="store_true", help="write summary.md alone (the figures take longest)")
    args = parser.parse_args(argv)
    def write() -> list[Path]:
        options = Options(base=args.base, seeds=tuple(parse_seeds(args.seeds)), min_seeds=args.min_seeds,
                          columns=parse_columns(args.column), resamples=args.resamples,
                          curve_resamples=args.curve_resamples, allow_mixed_code=args.allow_mixed_code,
                          figures=not args.no_figures)
        folder = args.folder or REPO / study_results(args.base)
        return make_summary(folder, args.out, args.conditions, options)

    return print_written(write, (SummaryError, SweepError, UserError, ValueError, FileNotFoundError))


if __name__ == "__main__":
    sys.exit(main())
