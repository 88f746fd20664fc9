"""The study's conditions, defined once: each a name, what it means, and its overrides of a base preset.

Why overrides of one base rather than presets of their own: a condition then differs from the
base only in what its name says, and a change of the base (its episodes, its held-out sets, a
lever) reaches every condition at once. The sweep runs ``--base PRESET`` (``default``) with the
conditions named by ``--conditions`` (the study's nine), and ``--list-conditions`` prints them.

``mixed`` (the teachers' goals plus as many goals the student draws itself) is not here: the
trainer has no curriculum that mixes teachers' goals with free ones yet.

``no-curriculum-near`` is the fair baseline of the student alone: ``no-curriculum``'s goals lie
anywhere in the free space, about 10.4 m from the start on average in the empty arena, beyond what
a 90-step attempt covers (~8.9 m), while the held-out goals lie 2-5 m away; its goals are drawn
like those.

``random-teacher`` also sets ``bc.target=trace``: random teachers have no actor whose policy the
student could clone, only their recorded traces. On the default base (trace BC already) it changes
nothing; on a base with ``bc.target: policy`` (the paper presets) it is what makes the condition
valid at all.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from amtc.runs.config import load_config
from amtc.runs.sections import Config

DEFAULT_BASE = "default"
"""The base preset of the study: the default run, in the empty arena."""

STUDY_RESULTS = {"default": "benchmarks/results/study/arena", "cpu-random": "benchmarks/results/study/random"}
"""Where each base's study commits its runs (relative to the repository root)."""

STUDY_SWEEPS = {"default": "runs/study/arena", "cpu-random": "runs/study/random"}
"""Each base's sweep folder in the commands the docs and summaries print."""

BASE_CONDITIONS = {"cpu-random": ("1x4", "2x2", "4x1", "no-bc", "no-curriculum")}
"""The conditions a base's study runs, where not all of them: part B (the random layout) runs five,
its runs costing 3.5x as much."""

PAPER_PRESETS = ("1-teacher", "2-teacher", "4-teacher", "no-curriculum", "no-bc", "random-teacher", "trace-bc")
"""The paper's presets (``configs/``), for ``--presets``: each run as it is, a condition of its own."""


@dataclass(frozen=True)
class Condition:
    """One arm of the study. ``preset`` is the preset it starts from; None takes the sweep's base."""

    name: str
    about: str
    overrides: tuple[str, ...] = ()
    preset: str | None = None

    def config(self, base: str = DEFAULT_BASE, extra: Sequence[str] = ()) -> Config:
        """This condition's config on ``base`` (validated), with ``extra`` overrides after its own."""
        return load_config(self.preset or base, [*self.overrides, *extra])


STUDY_CONDITIONS: tuple[Condition, ...] = (
    Condition("1x4", "the base: 1 teacher x 4 goals, trace BC, relabelling"),
    Condition("2x2", "2 teachers x 2 goals each (the same goals per episode, as the paper's Table 1)",
              ("game.n_teachers=2", "game.goals_per_teacher=2")),
    Condition("4x1", "4 teachers x 1 goal each", ("game.n_teachers=4", "game.goals_per_teacher=1")),
    Condition("random-teacher", "the teachers act at random and never learn (still trace BC and relabelling)",
              ("game.curriculum=random", "bc.target=trace")),
    Condition("no-bc", "no behaviour cloning", ("bc.weight=0",)),
    Condition("no-her", "no hindsight relabelling: the paper's method as written", ("her.goals=0",)),
    Condition("no-curriculum", "no teachers: the student alone on random goals, with the base's relabelling",
              ("game.curriculum=none", "bc.weight=0")),
    Condition("no-curriculum-no-her", "no teachers and no relabelling: the paper's baseline",
              ("game.curriculum=none", "bc.weight=0", "her.goals=0")),
    Condition("no-curriculum-near",
              "no teachers: the student alone on random goals 2-5 m away (as the held-out goals), with the base's "
              "relabelling", ("game.curriculum=none", "bc.weight=0", "game.goal_distance=[2.0,5.0]")),
)
"""The study's conditions, in the order its tables and figures list them."""


def study_condition(name: str) -> Condition:
    """The study's condition of that name; a ``KeyError`` naming the known ones otherwise."""
    for condition in STUDY_CONDITIONS:
        if condition.name == name:
            return condition
    raise KeyError(f"no condition {name!r}; the study's are {', '.join(c.name for c in STUDY_CONDITIONS)}")


def preset_conditions(presets: Sequence[str]) -> list[Condition]:
    """Whole presets as conditions, each named by its preset and run as it is (no overrides)."""
    return [Condition(preset, f"the {preset} preset as it is", (), preset=preset) for preset in presets]


def varied(conditions: Sequence[Condition], vary: str) -> list[Condition]:
    """Each condition once per value of ``vary`` (``KEY=V1,V2,...``), named ``NAME+LEAF=V``
    (``1x4+start_noise=0.25`` for ``game.start_noise``), the value's override after the
    condition's own: a curve over one setting, every point a condition of its own folder."""
    key, equals, values = vary.partition("=")
    key = key.strip()
    points = [value.strip() for value in values.split(",")]
    if not equals or not key or not all(points) or len(set(points)) != len(points):
        raise ValueError(f"--vary must look like KEY=V1,V2,... with distinct values, got {vary!r}")
    leaf = key.rpartition(".")[2]
    return [Condition(f"{condition.name}+{leaf}={value}", f"{condition.about}; {key}={value}",
                      (*condition.overrides, f"{key}={value}"), condition.preset)
            for condition in conditions for value in points]


def listing(conditions: Sequence[Condition] = STUDY_CONDITIONS, base: str | None = DEFAULT_BASE) -> str:
    """What ``--list-conditions`` prints: each condition's name, meaning and overrides of the
    base (``base`` None: the conditions are whole presets)."""
    if base is None:
        lines = ["conditions, each a whole preset run as it is:"]
    else:
        lines = [f"conditions of the study, each a change of the base preset ({base}):"]
    width = max(len(condition.name) for condition in conditions)
    for condition in conditions:
        changes = " ".join(condition.overrides) if condition.overrides else "(no overrides)"
        lines.append(f"  {condition.name:<{width}}  {condition.about}")
        lines.append(f"  {'':<{width}}    {changes}")
    return "\n".join(lines)


def base_conditions(base: str = DEFAULT_BASE) -> list[str]:
    """The names of the conditions ``base``'s study runs, in the study's order."""
    names = BASE_CONDITIONS.get(base)
    return [c.name for c in STUDY_CONDITIONS if names is None or c.name in names]


def study_command(base: str = DEFAULT_BASE) -> str:
    """The command that runs ``base``'s whole study (it skips the committed runs)."""
    option = "" if base == DEFAULT_BASE else f" --base {base}"
    return f"python -m benchmarks.study.sweep{option} --out {STUDY_SWEEPS.get(base, f'runs/study/{base}')} --jobs 2"


def study_results(base: str = DEFAULT_BASE) -> str:
    """Where ``base``'s study commits its runs (relative to the repository root)."""
    return STUDY_RESULTS.get(base, f"benchmarks/results/study/{base}")
