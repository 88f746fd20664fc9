"""The typed config: defaults, presets, overrides, and errors that name the key or file."""

import dataclasses
import re
import subprocess
import sys
import warnings

import pytest
import torch

from amtc.runs.config import (
    CONFIG_DIR,
    config_from_dict,
    config_to_dict,
    load_config,
    read_config,
    resolve_device,
    save_config,
)
from amtc.runs.sections import CONFIG_VERSION, Config, ConfigError, TD3Config, key_descriptions

PRESETS = sorted(p.stem for p in CONFIG_DIR.glob("*.yaml"))
PAPER_PRESETS = ["1-teacher", "2-teacher", "4-teacher", "no-curriculum", "no-bc", "random-teacher", "trace-bc"]


def test_defaults_are_the_papers_hyper_parameters():
    config = Config()
    assert config.version == CONFIG_VERSION
    assert (config.td3.gamma, config.td3.tau, config.td3.lr) == (0.99, 0.005, 3e-4)
    assert (config.td3.policy_noise, config.td3.noise_clip, config.td3.policy_delay) == (0.1, 0.2, 2)
    assert (config.td3.batch_size, config.td3.buffer_size) == (512, 5000)
    assert (config.game.teacher_steps, config.game.student_steps, config.game.success_radius) == (250, 375, 1.0)
    assert config.game.goal_offset is None
    assert config.game.goals_per_episode == 4


def test_all_expected_presets_exist_and_load():
    assert {"default", "smoke", *PAPER_PRESETS} <= set(PRESETS)
    for name in PRESETS:
        config = load_config(name)
        assert isinstance(config, Config)
        assert load_config(CONFIG_DIR / f"{name}.yaml") == config
        first_line = (CONFIG_DIR / f"{name}.yaml").read_text().splitlines()[0]
        assert first_line.startswith("# "), f"{name}.yaml must start with a comment line"


def test_paper_presets_define_the_paper_runs():
    shapes = {name: load_config(name) for name in PAPER_PRESETS}
    team = {name: (c.game.n_teachers, c.game.goals_per_teacher) for name, c in shapes.items()}
    assert team == {
        "1-teacher": (1, 4),
        "2-teacher": (2, 2),
        "4-teacher": (4, 1),
        "no-curriculum": (1, 4),
        "no-bc": (1, 4),
        "random-teacher": (1, 4),
        "trace-bc": (1, 4),
    }
    for config in shapes.values():
        assert config.network.preset == "paper"
        assert (config.td3.batch_size, config.td3.buffer_size) == (512, 5000)
        assert (config.game.teacher_steps, config.game.student_steps) == (250, 375)
        assert config.game.goals_per_episode == 4
    assert shapes["no-curriculum"].game.curriculum == "none"
    assert shapes["random-teacher"].game.curriculum == "random"
    assert shapes["random-teacher"].bc.weight > 0
    assert shapes["no-bc"].bc.weight == 0
    assert shapes["trace-bc"].bc.target == "trace"
    assert shapes["1-teacher"].bc.target == "policy"
    for config in shapes.values():
        assert config.her.goals == 0 and config.network.map_view is None, "new options stay off in the paper runs"


def test_the_her_presets_are_their_paper_runs_plus_relabelling():
    for name, base in (("her", "no-curriculum"), ("teachers-her", "trace-bc")):
        config = load_config(name)
        assert config.her.goals == 4
        assert dataclasses.replace(config, her=load_config(base).her) == load_config(base)


def test_none_loads_the_default_preset():
    assert load_config(None) == load_config("default")
    assert load_config(None) != Config()


def test_overrides_set_typed_values():
    config = load_config(
        "smoke",
        ["td3.lr=1e-3", "game.goal_offset=[0.6,0.8]", "bc.target=trace", "seed=7",
         "log.tensorboard=false", "env_steps=1000", "game.success_radius=2"],
    )
    assert config.td3.lr == 1e-3 and isinstance(config.td3.lr, float)
    assert config.game.goal_offset == (0.6, 0.8)
    assert config.bc.target == "trace"
    assert config.seed == 7
    assert config.log.tensorboard is False
    assert config.env_steps == 1000
    assert config.game.success_radius == 2.0 and isinstance(config.game.success_radius, float)
    assert load_config("smoke", ["env_steps=1000", "env_steps=null"]).env_steps is None


def test_overrides_win_over_the_preset_and_keep_its_other_keys():
    smoke = load_config("smoke")
    config = load_config("smoke", ["td3.batch_size=16"])
    assert config.td3.batch_size == 16
    assert config == dataclasses.replace(smoke, td3=dataclasses.replace(smoke.td3, batch_size=16))


@pytest.mark.parametrize(
    "override, key",
    [
        ("td3.batch_size=1.5", "td3.batch_size"),
        ("td3.batch_size=abc", "td3.batch_size"),
        ("td3.batch_size=true", "td3.batch_size"),
        ("td3.batch_size=-3", "td3.batch_size"),
        ("log.tensorboard=yes", "log.tensorboard"),
        ("log.tensorboard=1", "log.tensorboard"),
        ("td3.lr=fast", "td3.lr"),
        ("td3.gamma=1.5", "td3.gamma"),
        ("game.goal_offset=[0.8,0.6]", "game.goal_offset"),
        ("game.goal_offset=[0.6]", "game.goal_offset"),
        ("game.goal_offset=[0.6,x]", "game.goal_offset[1]"),
        ("game.layout=maze", "game.layout"),
        ("game.curriculum=teacher", "game.curriculum"),
        ("bc.target=trajectory", "bc.target"),
        ("network.preset=huge", "network.preset"),
        ("network.head=[64,0]", "network.head"),
        ("network.map_pool=0", "network.map_pool"),
        ("network.car_frame=yes", "network.car_frame"),
        ("network.goal_bearing=1", "network.goal_bearing"),
        ("eval.max_goal_distance=1.5", "eval.max_goal_distance"),
        ("eval.test_goals=-1", "eval.test_goals"),
        ("eval.test_racetrack_goals=-5", "eval.test_racetrack_goals"),
        ("eval.test_seed=-1", "eval.test_seed"),
        ("eval.test_seed=12345", "eval.test_seed"),
        ("eval.test_seed=12346", "eval.test_seed"),
        ("eval.hard_goals=-1", "eval.hard_goals"),
        ("eval.hard_seed=67891", "eval.hard_seed"),
        ("eval.hard_max_steps=0", "eval.hard_max_steps"),
        ("eval.hard_min_distance=1.5", "eval.hard_min_distance"),
        ("eval.hard_max_distance=4", "eval.hard_max_distance"),
        ("device=tpu", "device"),
        ("episodes=0", "episodes"),
        ("game.n_teachers=null", "game.n_teachers"),
        ("td3.buffer_size=8", "td3.buffer_size"),
        ("collector.processes=0", "collector.processes"),
        ("collector.processes=3", "collector.processes"),
    ],
)
def test_bad_override_values_name_the_key(override, key):
    with pytest.raises(ValueError, match="^" + re.escape(key) + " "):
        load_config("smoke", [override])


def test_a_test_seed_next_to_the_held_out_seed_is_refused_unless_there_is_no_test_set():
    with pytest.raises(ConfigError, match="eval.test_seed .* eval.seed"):
        load_config("smoke", ["eval.seed=100", "eval.test_seed=99"])
    off = load_config("smoke", ["eval.test_seed=12345", "eval.test_goals=0", "eval.test_racetrack_goals=0"])
    assert off.eval.test_seed == off.eval.seed
    assert (load_config("default").eval.test_goals, load_config("default").eval.test_racetrack_goals) == (50, 20)


def test_cross_field_errors_name_both_keys():
    with pytest.raises(ConfigError, match="network.egocentric needs network.car_frame"):
        load_config("smoke", ["network.egocentric=true", "network.car_frame=null"])
    with pytest.raises(ConfigError, match="td3.buffer_size.*td3.batch_size"):
        TD3Config(batch_size=64, buffer_size=32)
    with pytest.raises(ConfigError, match="bc.weight.*game.curriculum"):
        load_config("1-teacher", ["game.curriculum=none"])
    assert load_config("1-teacher", ["game.curriculum=none", "bc.weight=0"]).game.curriculum == "none"
    with pytest.raises(ConfigError, match="network.conv_channels has 2.*network.kernels has 3"):
        load_config("smoke", ["network.conv_channels=[8,16]", "network.kernels=[3,3,3]"])


NO_CURRICULUM = ["game.curriculum=none", "bc.weight=0"]


@pytest.mark.parametrize("curriculum", ["teachers", "random"])
def test_goal_distance_is_refused_when_teachers_set_the_goals(curriculum):
    with pytest.raises(ConfigError, match="game.goal_distance must be null unless curriculum is none"):
        load_config("smoke", [f"game.curriculum={curriculum}", "bc.target=trace", "game.goal_distance=[2.0,5.0]"])


@pytest.mark.parametrize("value", ["[1.0,5.0]", "[5.0,2.0]", "[2.0]", "[2.0,.inf]"])
def test_bad_goal_distances_are_config_errors_naming_the_key(value):
    with pytest.raises(ConfigError, match="game.goal_distance"):
        load_config("smoke", [*NO_CURRICULUM, f"game.goal_distance={value}"])


def test_goal_distance_reaches_the_no_curriculum_goal_env():
    from amtc.experiment.builders import game_kwargs
    from amtc.rollout.shards import no_curriculum_kwargs

    config = load_config("smoke", [*NO_CURRICULUM, "game.goal_distance=[2.0,5.0]"])
    assert config.game.goal_distance == (2.0, 5.0)
    assert no_curriculum_kwargs(game_kwargs(config))[1]["goal_distance"] == (2.0, 5.0)
    assert "goal_distance" not in game_kwargs(load_config("smoke", NO_CURRICULUM))


@pytest.mark.parametrize(
    "override, named",
    [
        ("td3.lrr=1", "'td3.lrr'"),
        ("seeds=1", "'seeds'"),
        ("trainer.lr=1", "'trainer'"),
        ("td3.lr.x=1", "'td3.lr.x'"),
    ],
)
def test_unknown_override_keys_are_named_with_the_valid_keys(override, named):
    with pytest.raises(ConfigError, match=named) as err:
        load_config("smoke", [override])
    assert "valid keys" in str(err.value)
    if override.startswith("td3."):
        assert "batch_size" in str(err.value)


def test_malformed_overrides():
    with pytest.raises(ConfigError, match="dotted.key=value"):
        load_config("smoke", ["td3.lr"])
    with pytest.raises(ConfigError, match="td3 is a section"):
        load_config("smoke", ["td3=1"])
    with pytest.raises(ConfigError, match="seed is not a section"):
        load_config("smoke", ["seed.x=1"])
    with pytest.raises(TypeError):
        load_config("smoke", "td3.lr=1")


def test_unknown_keys_in_yaml_name_the_key_and_the_file(tmp_path):
    top = tmp_path / "top.yaml"
    top.write_text("episodes: 3\nepisdes: 4\n")
    with pytest.raises(ConfigError, match=r"top\.yaml.*'episdes'.*valid keys.*episodes"):
        load_config(top)
    nested = tmp_path / "nested.yaml"
    nested.write_text("td3:\n  batch_size: 8\n  bach_size: 8\n")
    with pytest.raises(ConfigError, match=r"nested\.yaml.*'td3\.bach_size'.*valid keys.*batch_size"):
        load_config(nested)


def test_bad_value_in_yaml_names_the_key(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("game:\n  n_teachers: 0\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml.*game\.n_teachers must be positive"):
        load_config(path)
    path.write_text("td3: 3\n")
    with pytest.raises(ConfigError, match="td3 is a section"):
        load_config(path)
    path.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="mapping"):
        load_config(path)


def test_yaml_reads_exponent_floats(tmp_path):
    path = tmp_path / "lr.yaml"
    path.write_text("td3:\n  lr: 1e-4\n  tau: 5E-3\n")
    config = load_config(path)
    assert (config.td3.lr, config.td3.tau) == (1e-4, 5e-3)


def test_unparsable_yaml_names_the_file_and_line(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("seed: 1\ntd3:\n  lr: [1, 2\n  tau: 0.1\nepisodes: 2\n")
    with pytest.raises(ConfigError, match=r"broken\.yaml, line \d+: not valid YAML"):
        load_config(path)


def test_missing_file_names_the_path(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.yaml"):
        load_config(tmp_path / "nope.yaml")
    with pytest.raises(FileNotFoundError, match="no-such-preset.*presets by name.*smoke"):
        load_config("no-such-preset")


def test_other_config_version_is_an_error_naming_both(tmp_path):
    path = tmp_path / "v2.yaml"
    path.write_text("version: 2\n")
    with pytest.raises(ConfigError, match=f"version 2 .*version {CONFIG_VERSION}"):
        load_config(path)
    with pytest.raises(ConfigError, match=f"version 2 .*version {CONFIG_VERSION}"):
        config_from_dict({"version": 2})
    with pytest.raises(ConfigError, match="version"):
        load_config("smoke", ["version=2"])


def test_round_trip_through_dict_and_yaml(tmp_path):
    config = load_config("smoke", ["game.goal_offset=[0.6,0.8]", "network.head=[32,32]", "td3.lr=1e-5"])
    data = config_to_dict(config)
    assert isinstance(data["game"]["goal_offset"], list)
    assert config_from_dict(data) == config
    save_config(config, tmp_path / "config.yaml")
    assert read_config(tmp_path / "config.yaml") == config


def test_replace_validates():
    with pytest.raises(ConfigError, match="td3.policy_delay"):
        dataclasses.replace(TD3Config(), policy_delay=0)


def test_racetrack_layout_warns_it_is_held_out():
    with pytest.warns(UserWarning, match="held-out"):
        load_config("smoke", ["game.layout=racetrack"])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_config("smoke", ["game.layout=empty"])


def test_resolve_device():
    assert resolve_device(load_config("smoke", ["device=cpu"])) == torch.device("cpu")
    auto = resolve_device(load_config("smoke", ["device=auto"]))
    assert auto.type == ("cuda" if torch.cuda.is_available() else "cpu")
    if not torch.cuda.is_available():
        with pytest.raises(ConfigError, match="cuda"):
            resolve_device(load_config("smoke", ["device=cuda"]))


def test_random_teachers_with_policy_bc_is_refused_naming_bc_target():
    with pytest.raises(ValueError, match="bc.target"):
        load_config("random-teacher", ["bc.target=policy"])


def test_a_key_given_twice_in_a_preset_is_refused_naming_the_key_file_and_line(tmp_path):
    preset = tmp_path / "twice.yaml"
    preset.write_text("seed: 1\ntd3:\n  lr: 1e-3\n  lr: 1e-4\n")
    with pytest.raises(ConfigError, match=r"twice\.yaml, line 4.*duplicate key 'lr'"):
        load_config(preset)
    preset.write_text("seed: 1\nseed: 2\n")
    with pytest.raises(ConfigError, match=r"duplicate key 'seed'"):
        load_config(preset)


def test_an_empty_preset_is_refused_and_an_empty_mapping_means_the_defaults(tmp_path):
    empty = tmp_path / "empty.yaml"
    empty.write_text("# nothing yet\n")
    with pytest.raises(ConfigError, match=r"empty\.yaml: the file is empty"):
        load_config(empty)
    nothing = tmp_path / "nothing.yaml"
    nothing.write_text("{}\n")
    assert load_config(nothing) == Config()


def test_a_binary_preset_is_refused_naming_the_file(tmp_path):
    binary = tmp_path / "model.yaml"
    binary.write_bytes(b"\x80\x02}q\x00(X\x04\x00\x00\x00seedq\x01K\x01u.")
    with pytest.raises(ConfigError, match=r"model\.yaml: not a YAML text file"):
        load_config(binary)


def test_every_key_has_a_description_and_help_lists_it():
    from amtc.experiment.cli import _config_keys_help

    descriptions = key_descriptions()
    flat = []
    for name, value in config_to_dict(Config()).items():
        flat += [f"{name}.{key}" for key in value] if isinstance(value, dict) else [name]
    assert list(descriptions) == flat
    assert all(descriptions.values()), [key for key, text in descriptions.items() if not text]
    help_lines = _config_keys_help().splitlines()
    assert len(help_lines) == len(flat)
    for key, line in zip(flat, help_lines):
        assert line.split()[0].split("=")[0] == key and line.rstrip().endswith(descriptions[key])


def test_help_answers_without_importing_torch():
    code = ("import sys\nfrom amtc.experiment.cli import train_main\n"
            "try:\n    train_main(['--help'])\nexcept SystemExit:\n    pass\n"
            "assert 'torch' not in sys.modules, 'torch imported'\nassert 'pybullet' not in sys.modules\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "td3.lr=0.0003" in result.stdout and "Adam learning rate" in result.stdout


def test_cpu_random_is_the_default_run_in_the_random_layout_reading_a_map_window():
    """Without target clipping, pose-free inputs and 10-step returns: its three seeds were
    measured before the default took them."""
    config, default = load_config("cpu-random"), load_config("default")
    assert config.game.layout == "random" and config.network.map_view == "crop"
    assert not config.td3.clip_targets and default.td3.clip_targets
    assert not config.network.egocentric and default.network.egocentric
    assert config.td3.student_n_step == 1 and default.td3.student_n_step == 10
    assert dataclasses.replace(
        config, episodes=default.episodes,
        game=dataclasses.replace(config.game, layout=default.game.layout),
        network=dataclasses.replace(config.network, map_view=default.network.map_view, egocentric=True),
        td3=dataclasses.replace(config.td3, clip_targets=True, student_n_step=10),
        eval=dataclasses.replace(config.eval, hard_goals=0),
    ) == default
    assert config.eval.hard_goals == 50 and default.eval.hard_goals == 0


def test_clipped_targets_without_discount_need_a_zero_failure_reward():
    with pytest.raises(ConfigError, match="td3.clip_targets needs td3.gamma < 1"):
        load_config("default", ["td3.gamma=1", "game.student_failure_reward=-1"])
    assert load_config("default", ["td3.gamma=1"]).td3.clip_targets
    assert load_config("default", ["td3.gamma=1", "game.student_failure_reward=-1", "td3.clip_targets=false"])


def test_the_games_and_the_config_take_their_reward_and_radius_defaults_from_the_rules():
    """One place for the paper's sparse rewards and the success radius (amtc.envs.rules): the AEC
    game's, the student-alone env's and a run's game section's defaults are those constants."""
    import inspect

    from amtc.envs import rules
    from amtc.envs.goal_reaching import GoalReachingEnv
    from amtc.envs.teacher_student_v0 import raw_env
    from amtc.runs.sections import GameConfig

    expected = {"success_radius": rules.SUCCESS_RADIUS, "student_success_reward": rules.STUDENT_SUCCESS_REWARD,
                "student_failure_reward": rules.STUDENT_FAILURE_REWARD,
                "teacher_success_reward": rules.TEACHER_SUCCESS_REWARD,
                "teacher_failure_reward": rules.TEACHER_FAILURE_REWARD}
    game = inspect.signature(raw_env.__init__).parameters
    alone = inspect.signature(GoalReachingEnv.__init__).parameters
    assert {key: game[key].default for key in expected} == expected
    assert {key: getattr(GameConfig(), key) for key in expected} == expected
    assert (alone["success_radius"].default, alone["success_reward"].default, alone["failure_reward"].default) == (
        rules.SUCCESS_RADIUS, rules.STUDENT_SUCCESS_REWARD, rules.STUDENT_FAILURE_REWARD)
    assert expected == {"success_radius": 1.0, "student_success_reward": 5.0, "student_failure_reward": 0.0,
                        "teacher_success_reward": -5.0, "teacher_failure_reward": 5.0}, "the paper's values"
