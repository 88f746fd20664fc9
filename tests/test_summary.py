"""The study's summary on made-up committed runs with known answers: the per-condition IQMs, the
claims answered by the fixed rule, missing and unfinished runs named, mixed code refused, the
column names taken as given, the same file from the same runs."""

import pytest
from study_runs import write_study_run

from benchmarks.study.claims import CLAIMS
from benchmarks.study.figures import ALL_CONDITIONS_FILE, REWARD_FILE, claim_file
from benchmarks.study.summary import Options, main, make_summary

pytestmark = pytest.mark.slow  # subprocesses and whole runs: not in the quick lane (-m "not slow")

FAST = Options(resamples=300, curve_resamples=20)
NUMBERS = Options(resamples=300, figures=False)
FINALS = {"1x4": 0.80, "2x2": 0.82, "4x1": 0.85, "random-teacher": 0.60, "no-bc": 0.30, "no-her": 0.50,
          "no-curriculum": 0.30, "no-curriculum-no-her": 0.10, "no-curriculum-near": 0.25}
"""Each condition's final test success at seed 0; seed k adds 0.02 k."""
PNG = b"\x89PNG\r\n\x1a\n"


def claim_answers(text):
    rows = [line.split(" | ") for line in text.splitlines() if line.startswith(("| C", "| Q"))]
    return {row[0].strip("| "): row[2].strip("*") for row in rows}


def cells(text, condition):
    row = next(line for line in text.splitlines() if line.startswith(f"| {condition} | ") and "(" in line)
    return [cell.strip() for cell in row.split("|")[1:-1]]


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """Every condition x seeds 0-4 but 4x1 seed 4 (missing) and no-her seed 3 (cut at episode 400)."""
    results = tmp_path_factory.mktemp("study") / "arena"
    for name, final in FINALS.items():
        for seed in range(5):
            if (name, seed) == ("4x1", 4):
                continue
            reward = {"1x4": 4.0, "2x2": 3.0, "4x1": 2.0}.get(name, 4.0) + 0.1 * seed
            write_study_run(results, name, seed, final + 0.02 * seed, reward=reward,
                            last_episode=400 if (name, seed) == ("no-her", 3) else None)
    written = make_summary(results, options=FAST)
    return results, written, (results / "summary.md").read_text()


def test_the_summary_and_its_figures_are_written(study):
    results, written, _ = study
    names = ["summary.md", ALL_CONDITIONS_FILE, REWARD_FILE, *(claim_file(claim) for claim in CLAIMS)]
    assert sorted(path.name for path in written) == sorted(names)
    for name in names[1:]:
        assert (results / name).read_bytes().startswith(PNG)


def test_each_condition_gets_the_iqm_of_its_seeds_and_the_missing_runs_are_named(study):
    _, _, text = study
    one = cells(text, "1x4")
    assert one[1] == "5 (0,1,2,3,4)"
    assert one[2].startswith("0.84 [")   # IQM of 0.80 .. 0.88: the mean of 0.82, 0.84, 0.86
    assert one[4].startswith("0.74 [")   # held-out: 0.1 below
    assert one[-2:] == ["18.0", "432,000"]  # 1.5 s and 600 env steps an episode, seed 2 (even) at 720
    assert cells(text, "4x1")[1] == "4 (0,1,2,3)" and cells(text, "no-her")[1] == "4 (0,1,2,4)"
    assert "Missing (not committed yet): 4x1 seed 4." in text
    assert "Unfinished (short of their episodes; left out): no-her seed 3." in text
    assert f"commit `{'a' * 40}`: 43 runs" in text


def test_claims_are_answered_by_the_rule_and_wait_for_missing_seeds(study):
    _, _, text = study
    assert claim_answers(text) == {"C1": "supported", "C2": "not yet decidable", "C3": "supported",
                                   "C4": "not yet decidable", "Q1": "supported", "Q2": "supported",
                                   "Q3": "not yet decidable"}
    c1 = next(line for line in text.splitlines() if line.startswith("| C1 |"))
    assert "1x4 > no-curriculum (test): P = " in c1 and "at 259,200 env steps: holds" in c1
    assert "1x4 > no-curriculum-near (test): P = " in c1
    assert "| 4x1 over 1x4 | at each run's end (equal episodes) | 0.85 [" in text  # 17 of 20 pairs


def test_how_soon_each_condition_reaches_0_7_counts_the_runs_that_never_do_as_later(study):
    _, _, text = study
    section = text.split("## How soon each condition learns")[1].split("## Claims")[0]
    rows = {line.split(" | ")[0].strip("| "): [cell.strip() for cell in line.split("|")[2:-1]]
            for line in section.splitlines() if line.startswith("| ") and not line.startswith("| condition")}
    # 1x4 ends at 0.80-0.88 rising linearly over 720 episodes: first at 0.7 at planned episode 640, 640,
    # 600, 600, 600 (odd seeds an episode late), 600 env steps an episode
    assert rows["1x4"] == ["360,600", "601", "384,000, 384,600, 360,000, 360,600, 360,000", "0"]
    assert rows["no-curriculum"] == ["never", "never", "never, never, never, never, never", "5"]
    assert rows["4x1"][3] == "0" and len(rows["4x1"][2].split(", ")) == 4  # seed 4 is missing


def test_the_harder_set_is_reported_beside_when_the_runs_have_it_and_decides_nothing(study, tmp_path):
    assert "## The harder set" not in study[2]
    for seed in range(5):
        write_study_run(tmp_path, "1x4", seed, 0.8, hard=0.90 - 0.01 * seed)
        write_study_run(tmp_path, "no-bc", seed, 0.8, hard=0.5)
    make_summary(tmp_path, names=["1x4", "no-bc"], options=NUMBERS)
    text = (tmp_path / "summary.md").read_text()
    section = text.split("## The harder set (descriptive)")[1].split("## How soon")[0]
    assert "goals 5-8 m away, 150 steps an attempt, fresh layouts" in section
    assert "| 1x4 | 5 | 0.88 [" in section and "| no-bc | 5 | 0.50 [0.50, 0.50] |" in section
    assert "| 1x4 over no-bc | 1.00 [1.00, 1.00] |" in section
    assert claim_answers(text) == {"C3": "inconclusive"}  # the test set decides: 1x4 ties no-bc there


def test_the_same_runs_give_the_same_summary(study, tmp_path):
    results, _, text = study
    assert make_summary(results, tmp_path, options=NUMBERS) == [tmp_path / "summary.md"]
    assert (tmp_path / "summary.md").read_text() == text


@pytest.mark.parametrize("no_her, answer", [(0.95, "refuted"), (0.78, "inconclusive"), (0.5, "supported")])
def test_q3_is_refuted_inconclusive_or_supported_by_where_its_interval_lies(tmp_path, no_her, answer):
    for seed in range(5):
        write_study_run(tmp_path, "1x4", seed, 0.8 + 0.02 * seed)
        write_study_run(tmp_path, "no-her", seed, no_her + (0.03 if seed % 2 else -0.03) * seed)
    make_summary(tmp_path, names=["1x4", "no-her"], options=NUMBERS)
    assert claim_answers((tmp_path / "summary.md").read_text()) == {"Q3": answer}


def test_runs_from_other_trainer_code_are_refused_unless_allowed(tmp_path, capsys):
    for seed in range(2):
        write_study_run(tmp_path, "1x4", seed, 0.8, commit="b" * 40, trainer="1" * 40)
        write_study_run(tmp_path, "no-bc", seed, 0.3, commit="c" * 40 if seed else "b" * 40,
                        trainer="2" * 40 if seed else "1" * 40)
    argv = [str(tmp_path), "--conditions", "1x4", "no-bc", "--seeds", "0-1", "--resamples", "100",
            "--curve-resamples", "10"]
    assert main(argv) == 2
    error = capsys.readouterr().err
    assert "commits whose trainer code" in error and f"commit `{'c' * 40}`: 1 runs" in error
    assert not (tmp_path / "summary.md").exists()
    assert main([*argv, "--allow-mixed-code"]) == 0
    assert "**Mixed code, allowed by --allow-mixed-code**" in (tmp_path / "summary.md").read_text()
    write_study_run(tmp_path, "no-bc", 1, 0.3, commit="b" * 40, dirty=True, trainer="1" * 40)
    assert main(argv) == 2 and "uncommitted trainer changes" in capsys.readouterr().err


def test_commits_that_differ_only_outside_the_trainer_count_as_one_and_unknown_ones_are_named(tmp_path, capsys):
    argv = [str(tmp_path), "--conditions", "1x4", "--seeds", "0-2", "--resamples", "100", "--no-figures"]
    write_study_run(tmp_path, "1x4", 0, 0.8, commit="b" * 40, trainer="1" * 40)
    write_study_run(tmp_path, "1x4", 1, 0.8, commit="c" * 40, trainer="1" * 40)
    assert main(argv) == 0 and "Mixed code" not in (tmp_path / "summary.md").read_text()
    write_study_run(tmp_path, "1x4", 2, 0.8, commit="d" * 40, trainer=None)
    assert main(argv) == 2
    error = capsys.readouterr().err
    assert f"name commits this repository does not have ({'d' * 12}) and keep no fingerprint" in error


def test_the_columns_are_parameters_and_an_empty_study_is_all_missing(tmp_path, capsys):
    for seed in range(3):
        folder = write_study_run(tmp_path, "1x4", seed, 0.5 + 0.1 * seed)
        metrics = folder / "metrics.csv"
        metrics.write_text(metrics.read_text().replace("test_success_rate", "fresh_success", 1))
    argv = [str(tmp_path), "--conditions", "1x4", "no-bc", "--seeds", "0-2", "--resamples", "100",
            "--curve-resamples", "10"]
    assert main([*argv, "--column", "test=fresh_success"]) == 0
    text = (tmp_path / "summary.md").read_text()
    assert cells(text, "1x4")[2].startswith("0.60 [")
    assert "Missing (not committed yet): no-bc seed 0, no-bc seed 1, no-bc seed 2." in text
    assert main([*argv, "--column", "tset=x"]) == 2 and "must be ROLE=NAME" in capsys.readouterr().err
    empty = tmp_path / "empty"
    assert main([str(empty), "--resamples", "100", "--curve-resamples", "10"]) == 0
    assert set(claim_answers((empty / "summary.md").read_text()).values()) == {"not yet decidable"}
