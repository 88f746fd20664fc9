"""The study's conditions: each loads into a valid config that differs from the base only where
its overrides say, the sweep lists them, and runs them (or whole presets) on the base."""

import pytest

from amtc.runs.config import config_to_dict, load_config
from amtc.runs.sections import ConfigError
from benchmarks.study.conditions import (
    STUDY_CONDITIONS,
    base_conditions,
    preset_conditions,
    study_command,
    study_condition,
)
from benchmarks.study.sweep import main, parse_args, plan, results_folder
from benchmarks.study.sweep_errors import SweepError

NAMES = ["1x4", "2x2", "4x1", "random-teacher", "no-bc", "no-her", "no-curriculum", "no-curriculum-no-her",
         "no-curriculum-near"]


def flat(data, prefix=""):
    out = {}
    for key, value in data.items():
        if isinstance(value, dict):
            out.update(flat(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def test_the_study_has_the_issues_conditions_in_order():
    assert [condition.name for condition in STUDY_CONDITIONS] == NAMES
    assert all(condition.about and condition.preset is None for condition in STUDY_CONDITIONS)


@pytest.mark.parametrize("base", ["default", "1-teacher"])
def test_each_condition_is_a_valid_config_that_differs_from_the_base_only_by_its_overrides(base):
    reference = flat(config_to_dict(load_config(base)))
    for condition in STUDY_CONDITIONS:
        config = flat(config_to_dict(condition.config(base)))
        changed = {key for key in reference if config[key] != reference[key]}
        named = {override.partition("=")[0] for override in condition.overrides}
        assert changed <= named, (condition.name, changed - named)
        if base == "default":
            assert bool(changed) == (condition.name != "1x4"), condition.name
        assert config["game.n_teachers"] * config["game.goals_per_teacher"] == 4, condition.name
        assert config["episodes"] == reference["episodes"] and config["eval.test_goals"] == reference["eval.test_goals"]


def test_what_each_condition_means_on_the_default_base():
    config = {c.name: c.config("default") for c in STUDY_CONDITIONS}
    assert (config["4x1"].game.n_teachers, config["2x2"].game.n_teachers) == (4, 2)
    assert config["random-teacher"].game.curriculum == "random" and config["random-teacher"].bc.weight > 0
    assert config["no-bc"].bc.weight == 0 and config["no-her"].her.goals == 0
    assert config["no-curriculum"].game.curriculum == "none" and config["no-curriculum"].her.goals == 4
    assert config["no-curriculum-no-her"].her.goals == 0
    near = config["no-curriculum-near"]
    assert near.game.curriculum == "none" and near.her.goals == 4 and near.game.goal_distance == (2.0, 5.0)
    assert config["no-curriculum"].game.goal_distance is None


def test_the_overrides_are_what_config_validation_needs():
    """Without bc.weight=0, no curriculum is an invalid config; random teachers need trace BC."""
    with pytest.raises(ConfigError, match="bc.weight must be 0"):
        load_config("default", ["game.curriculum=none"])
    with pytest.raises(ConfigError, match="bc.target must be trace"):
        load_config("1-teacher", ["game.curriculum=random"])


def test_list_conditions_prints_each_with_its_overrides_and_runs_nothing(capsys, tmp_path):
    assert main(["--list-conditions"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "conditions of the study, each a change of the base preset (default):"
    for condition in STUDY_CONDITIONS:
        at = next(i for i, line in enumerate(lines) if line.split()[:1] == [condition.name])
        assert condition.about in lines[at]
        assert lines[at + 1].strip() == (" ".join(condition.overrides) or "(no overrides)")
    assert main(["--list-conditions", "--presets", "1-teacher"]) == 0
    assert "1-teacher  the 1-teacher preset as it is" in capsys.readouterr().out


def test_the_sweep_runs_the_base_with_each_conditions_overrides(tmp_path):
    jobs = plan(tmp_path, [study_condition("2x2"), study_condition("no-bc")], [3], ["td3.lr=0.001"])
    assert [job.path for job in jobs] == [tmp_path / "2x2" / "seed3", tmp_path / "no-bc" / "seed3"]
    assert jobs[0].command()[3:6] == ["--config", "default", "--out"]
    assert jobs[0].overrides == ("game.n_teachers=2", "game.goals_per_teacher=2", "td3.lr=0.001", "seed=3",
                                 "threads=1", "log.progress_bar=false")
    assert jobs[0].config().episodes == load_config("default").episodes and jobs[0].env_steps is None
    paper, = plan(tmp_path, preset_conditions(["1-teacher"]), [0], [], 5000)
    assert paper.preset == "1-teacher" and "env_steps=5000" in paper.overrides


def test_unknown_conditions_and_base_with_presets_are_refused(tmp_path, capsys):
    assert main(["--out", str(tmp_path / "s"), "--conditions", "1x4", "8x1", "--dry-run"]) == 2
    assert "no condition '8x1'; the study's are 1x4, 2x2" in capsys.readouterr().err
    assert main(["--out", str(tmp_path / "s"), "--presets", "1-teacher", "--base", "default", "--dry-run"]) == 2
    assert main(["--dry-run"]) == 2 and "--out is required" in capsys.readouterr().err
    with pytest.raises(SweepError, match="the sweep sets episodes itself"):
        plan(tmp_path, [study_condition("1x4")], [0], ["episodes=3"])
    assert not (tmp_path / "s").exists()


def test_the_study_commits_to_its_folder_unless_its_runs_are_changed():
    assert results_folder(parse_args(["--out", "x"])).parts[-3:] == ("results", "study", "arena")
    assert results_folder(parse_args(["--out", "x", "--conditions", "1x4", "--seeds", "7"])) is not None
    assert results_folder(parse_args(["--out", "x", "--base", "cpu-random"])).parts[-3:] == ("results", "study",
                                                                                            "random")
    for changed in (["--override", "td3.lr=0.01"], ["--env-steps", "100"], ["--presets", "1-teacher"],
                    ["--results", "none"], ["--base", "1-teacher"]):
        assert results_folder(parse_args(["--out", "x", *changed])) is None, changed
    assert str(results_folder(parse_args(["--out", "x", "--results", "somewhere"]))) == "somewhere"


def test_part_b_runs_its_five_conditions_in_the_random_layout_and_says_how(tmp_path, capsys):
    assert base_conditions("cpu-random") == ["1x4", "2x2", "4x1", "no-bc", "no-curriculum"]
    assert base_conditions("default") == [c.name for c in STUDY_CONDITIONS]
    assert study_command("cpu-random") == ("python -m benchmarks.study.sweep --base cpu-random --out runs/study/random "
                                           "--jobs 2")
    assert study_command() == "python -m benchmarks.study.sweep --out runs/study/arena --jobs 2"
    assert main(["--out", str(tmp_path / "s"), "--base", "cpu-random", "--dry-run"]) == 0
    listed = capsys.readouterr().out
    assert "--config cpu-random" in listed
    assert all(f"/{name}/seed4 " in listed for name in base_conditions("cpu-random"))
    assert "/no-her/" not in listed and "/random-teacher/" not in listed
