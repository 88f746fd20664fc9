import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn

from amtc.learning.bc_loss import BCLoss
from amtc.learning.networks import make_actor

MAP = 4  # the loss does not care about the map size: tiny maps keep these tests exact and quick


class GoalTimesWeight(nn.Module):
    """Student: action = goal * w, so the loss is easy to compute by hand."""

    def __init__(self):
        super().__init__()
        self.w = nn.Parameter(torch.tensor([1.0, -2.0]))

    def forward(self, state, occupancy):
        assert state.shape[-1] == 9 and occupancy.shape[-3] == 3
        return state[..., 7:9] * self.w


class TeacherFromView(nn.Module):
    """Teacher: reads only its own view, action = (mean of obstacle channel + b, x + y)."""

    def __init__(self, bias):
        super().__init__()
        self.b = nn.Parameter(torch.tensor(float(bias)))

    def forward(self, state, occupancy):
        assert state.shape[-1] == 7 and occupancy.shape[-3] == 2
        obstacles = occupancy[..., 1, :, :].float().mean((-1, -2))
        return torch.stack([obstacles + self.b, state[..., 0] + state[..., 1]], dim=-1)


def module(net, state="state", occupancy="occupancy", action="action"):
    return TensorDictModule(net, in_keys=[state, occupancy], out_keys=[action])


def example_batch():
    state = torch.tensor(
        [
            [1.0, 2.0, 0, 0, 0, 0, 0, 0.5, 1.0],
            [-1.0, 0.5, 0, 0, 0, 0, 0, 2.0, 0.0],
            [0.0, 0.0, 0, 0, 0, 0, 0, -1.0, 1.0],
        ]
    )
    occupancy = torch.zeros(3, 3, MAP, MAP, dtype=torch.uint8)
    occupancy[0, 1, :2] = 1  # obstacle mean 0.5
    occupancy[1, 1, 0, 0] = 1  # obstacle mean 1/16
    occupancy[:, 2] = 1  # the goal channel: a teacher must not see it
    action = torch.tensor([[0.2, 0.1], [0.0, -0.3], [1.0, 0.6]])
    return TensorDict(
        {"state": state, "occupancy": occupancy, "action": action, "teacher_index": torch.tensor([1, 0, 1])},
        batch_size=[3],
    )


def hand_student_actions():
    return torch.tensor([[0.5, -2.0], [2.0, 0.0], [-1.0, -2.0]])


def test_policy_target_matches_hand_computation_with_mixed_teachers():
    teachers = [module(TeacherFromView(0.0)), module(TeacherFromView(10.0))]
    loss = BCLoss(module(GoalTimesWeight()), teachers, target="policy", weight=0.5)
    out = loss(example_batch())
    # rows 0 and 2 belong to teacher 1 (b = 10), row 1 to teacher 0 (b = 0)
    teacher_actions = torch.tensor([[0.5 + 10.0, 3.0], [1 / 16, -0.5], [0.0 + 10.0, 0.0]])
    distance = (hand_student_actions() - teacher_actions).pow(2).sum(-1).mean()
    torch.testing.assert_close(out["bc_distance"], distance)
    torch.testing.assert_close(out["loss_bc"], 0.5 * distance)


def test_trace_target_matches_hand_computation():
    loss = BCLoss(module(GoalTimesWeight()), target="trace", weight=2.0)
    batch = example_batch()
    out = loss(batch)
    distance = (hand_student_actions() - batch["action"]).pow(2).sum(-1).mean()
    torch.testing.assert_close(out["loss_bc"], 2.0 * distance)
    torch.testing.assert_close(batch["action"], example_batch()["action"])  # recorded actions untouched


def test_gradient_reaches_only_the_student_actor():
    student = module(GoalTimesWeight())
    teachers = [module(TeacherFromView(0.0)), module(TeacherFromView(1.0))]
    loss = BCLoss(student, teachers, target="policy", weight=1.0)
    loss(example_batch())["loss_bc"].backward()
    assert student.module.w.grad is not None and student.module.w.grad.abs().sum() > 0
    assert all(teacher.module.b.grad is None for teacher in teachers)
    assert set(loss.parameters()) == set(student.parameters())


def test_real_actors_policy_target_uses_each_rows_teacher_view():
    torch.manual_seed(0)
    student = make_actor(state_dim=9, map_channels=3)
    teachers = [make_actor(state_dim=7, map_channels=2) for _ in range(2)]
    generator = torch.Generator().manual_seed(0)
    batch = TensorDict(
        {
            "state": torch.randn(6, 9, generator=generator),
            "occupancy": (torch.rand(6, 3, 75, 75, generator=generator) < 0.2).to(torch.uint8),
            "teacher_index": torch.tensor([0, 1, 1, 0, 1, 0]),
        },
        batch_size=[6],
    )
    out = BCLoss(student, teachers, target="policy", weight=3.0)(batch)
    with torch.no_grad():
        mine = student(batch.clone())["action"]
        theirs = torch.stack(
            [
                teachers[int(t)](TensorDict(state=s[:7], occupancy=o[:2]))["action"]
                for s, o, t in zip(batch["state"], batch["occupancy"], batch["teacher_index"])
            ]
        )
    torch.testing.assert_close(out["loss_bc"], 3.0 * (mine - theirs).pow(2).sum(-1).mean())


def test_set_keys_reads_renamed_entries():
    keys = dict(state="obs", occupancy="map", action="act")
    teachers = [module(TeacherFromView(0.0), **keys), module(TeacherFromView(10.0), **keys)]
    loss = BCLoss(module(GoalTimesWeight(), **keys), teachers, target="policy", weight=0.5)
    loss.set_keys(teacher_index="goal_setter", **keys)
    batch = example_batch()
    renamed = TensorDict(
        obs=batch["state"], map=batch["occupancy"], act=batch["action"], goal_setter=batch["teacher_index"],
        batch_size=[3],
    )
    reference = BCLoss(module(GoalTimesWeight()), [module(TeacherFromView(0.0)), module(TeacherFromView(10.0))],
                       target="policy", weight=0.5)
    torch.testing.assert_close(loss(renamed)["loss_bc"], reference(batch)["loss_bc"])
    assert set(loss.in_keys) == {"obs", "map", "goal_setter"}
    with pytest.raises(ValueError, match="not an accepted"):
        loss.set_keys(goal="g")


def test_trace_set_keys_renames_the_recorded_action():
    loss = BCLoss(module(GoalTimesWeight(), action="recorded"), target="trace", weight=1.0)
    loss.set_keys(action="recorded")
    batch = example_batch().rename_key_("action", "recorded")
    expected = (hand_student_actions() - batch["recorded"]).pow(2).sum(-1).mean()
    torch.testing.assert_close(loss(batch)["loss_bc"], expected)


def test_bad_teacher_index_raises():
    loss = BCLoss(module(GoalTimesWeight()), [module(TeacherFromView(0.0))], target="policy", weight=1.0)
    batch = example_batch()  # uses teacher 1, but there is only teacher 0
    with pytest.raises(ValueError, match="teacher_index"):
        loss(batch)
    batch["teacher_index"] = torch.tensor([0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="integer"):
        loss(batch)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(target="goal", weight=1.0), "target"),
        (dict(target="trace", weight=-1.0), "weight"),
        (dict(target="policy", weight=1.0), "teacher"),
    ],
)
def test_bad_configuration_raises(kwargs, match):
    with pytest.raises(ValueError, match=match):
        BCLoss(module(GoalTimesWeight()), **kwargs)
