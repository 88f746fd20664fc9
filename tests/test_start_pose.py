"""network.teacher_start: teachers read the trial's start pose, in collection and in replay."""

import pytest
import torch
from tensordict.nn import TensorDictModuleBase, TensorDictSequential

from amtc.experiment.builders import make_agents, make_buffers, make_policies, make_relabeller
from amtc.experiment.config import ConfigError, load_config
from amtc.experiment.train import store
from amtc.learning.start_pose import RememberStart, start_pose, with_start
from amtc.learning.trials import TrialAssembler
from amtc.rollout.batch_env import TeacherStudentBatchEnv
from amtc.rollout.collector import make_collector
from amtc.rollout.policy import CurriculumPolicy, UniformPolicy
from amtc.envs.car import ACTION_HIGH, ACTION_LOW

GAME = dict(n_teachers=2, goals_per_teacher=1, teacher_steps=6, student_steps=5, layout="empty")


class StartAsAction(TensorDictModuleBase):
    """Writes the start pose its input state carries as the action: [0.5 + x0 / 100, y0 / 100]."""

    def __init__(self):
        super().__init__()
        self.in_keys, self.out_keys = ["state"], ["action"]

    def forward(self, tensordict):
        assert tensordict["state"].shape[-1] == 10
        start = tensordict["state"][:, 7:9]
        return tensordict.set("action", torch.stack([0.5 + start[:, 0] / 100, start[:, 1] / 100], -1))


def collect(batch_turns=40):
    torch.manual_seed(0)
    env = TeacherStudentBatchEnv(3, seed=0, **GAME)
    uniform = UniformPolicy(ACTION_LOW, ACTION_HIGH)
    teacher = TensorDictSequential(RememberStart(), StartAsAction())
    policy = CurriculumPolicy({"teacher_0": teacher, "teacher_1": teacher, "student": uniform}, n_teachers=2)
    collector = make_collector(env, policy, frames_per_batch=3 * batch_turns)
    batch = next(iter(collector)).clone()
    collector.shutdown()
    env.close()
    return batch


def test_in_collection_each_teacher_turn_sees_the_pose_of_its_trials_first_turn():
    batch = collect()
    checked = 0
    for game in range(3):
        rows = batch[game]
        start = None
        for row in rows:
            if row["phase"].item() != 0:
                continue
            if row["is_init"].item():
                start = row["teacher", "state"][[0, 1]]
            assert start is not None
            decoded = torch.stack([(row["action"][0] - 0.5) * 100, row["action"][1] * 100])
            assert torch.allclose(decoded, start, atol=1e-4)
            checked += 1
    assert checked > 3 * 2 * 6


def test_with_start_appends_the_first_state_pose_to_every_transition_of_the_trial():
    batch = collect()
    trials = TrialAssembler(3).add(batch)
    teacher = trials[0].teacher
    extended = with_start(teacher)
    first = teacher["state"][0]
    expected = torch.stack([first[0], first[1], first[4]])
    assert extended["state"].shape == (teacher.shape[0], 10)
    assert torch.equal(extended["state"][:, :7], teacher["state"])
    assert torch.equal(extended["next", "state"][:, :7], teacher["next", "state"])
    assert (extended["state"][:, 7:] == expected).all() and (extended["next", "state"][:, 7:] == expected).all()
    assert teacher["state"].shape[-1] == 7 and torch.equal(start_pose(teacher["state"][:1])[0], expected)


def test_only_the_teacher_buffers_and_networks_get_the_start():
    config = load_config("default", ["network.teacher_start=true", "td3.buffer_size=1000"])
    trials = TrialAssembler(3).add(collect())
    buffers = make_buffers(config)
    for trial in trials:
        store(trial, buffers, make_relabeller(config), maps=False, drives=True, teacher_start=True)
    teacher_buffer = next(buffers[g] for g in buffers if g.startswith("teacher") and len(buffers[g]))
    assert teacher_buffer[:1]["state"].shape[-1] == 10
    assert buffers["student"][:1]["state"].shape[-1] == 9 and buffers["trace"][:1]["state"].shape[-1] == 9

    agents = make_agents(config, torch.device("cpu"))
    state = torch.zeros(2, 10)
    state[1, 7:9] = torch.tensor([3.0, -2.0])
    actions = agents["teacher_0"].actor(state=state, occupancy=torch.zeros(2, 2, 1, 1, dtype=torch.uint8))
    assert not torch.equal(actions[0], actions[1])
    plain = make_agents(load_config("default"), torch.device("cpu"))
    # Input widths of the state layer: the state, its car-frame features and a bearing.
    assert input_width(agents["teacher_0"]) == 10 + 5 + 1 and input_width(plain["teacher_0"]) == 7 + 2
    assert input_width(agents["student"]) == input_width(plain["student"]) == 9 + 5 + 1


def input_width(agent) -> int:
    return dict(agent.actor.named_parameters())["module.encoder.vector.0.weight"].shape[1]


def test_policies_remember_the_start_only_with_the_option():
    on, off = load_config("default", ["network.teacher_start=true"]), load_config("default")
    device = torch.device("cpu")
    with_option = make_policies(on, make_agents(on, device), explore=True)
    without = make_policies(off, make_agents(off, device), explore=True)
    assert isinstance(with_option["teacher_0"].module[0], RememberStart)
    assert not isinstance(without["teacher_0"], TensorDictSequential) or \
        not any(isinstance(m, RememberStart) for m in without["teacher_0"].module)
    assert not any(isinstance(m, RememberStart) for m in getattr(with_option["student"], "module", []))


@pytest.mark.parametrize("overrides, named", [
    (["network.teacher_start=1"], "network.teacher_start"),
    (["network.teacher_start=true", "game.curriculum=none", "bc.weight=0"], "network.teacher_start"),
    (["network.teacher_start=true", "bc.target=policy"], "bc.target trace"),
])
def test_bad_teacher_start_settings_name_the_key(overrides, named):
    with pytest.raises(ConfigError, match=named):
        load_config("default", overrides)
