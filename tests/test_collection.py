import torch
from tensordict.nn import TensorDictModuleBase
from uniform_policy import uniform_curriculum_policy

from amtc.learning.trials import TrialAssembler
from amtc.rollout.batch_env import TeacherStudentBatchEnv
from amtc.rollout.collector import make_collector
from amtc.rollout.policy import CurriculumPolicy

GAME = dict(n_teachers=2, goals_per_teacher=1, teacher_steps=6, student_steps=5, layout="empty")


class ConstantPolicy(TensorDictModuleBase):
    """Writes one fixed action and records the inputs it was given."""

    def __init__(self, throttle: float):
        super().__init__()
        self.in_keys, self.out_keys = ["state", "occupancy"], ["action"]
        self.throttle = throttle
        self.seen = []

    def forward(self, tensordict):
        self.seen.append(tensordict["state"].clone())
        action = torch.tensor([self.throttle, 0.0]).expand(tensordict.shape[0], 2)
        return tensordict.set("action", action.clone())


def uniform_collector(num_games=3, batch_turns=8, seed=0, **game):
    torch.manual_seed(seed)
    env = TeacherStudentBatchEnv(num_games, seed=seed, **(GAME | game))
    policy = uniform_curriculum_policy(env.n_teachers)
    return make_collector(env, policy, frames_per_batch=num_games * batch_turns), env


def test_policy_routes_each_row_to_the_acting_agent():
    env = TeacherStudentBatchEnv(4, seed=1, **GAME)
    policies = {"teacher_0": ConstantPolicy(0.1), "teacher_1": ConstantPolicy(0.2),
                "student": ConstantPolicy(0.3)}
    collector = make_collector(env, CurriculumPolicy(policies, 2), frames_per_batch=4 * 20)
    batch = next(iter(collector))
    expected = torch.where(batch["phase"] == 1, 0.3, torch.where(batch["teacher_index"] == 0, 0.1, 0.2))
    assert torch.equal(batch["action"][..., 0], expected)
    assert set(batch["phase"].unique().tolist()) == {0, 1}
    assert set(batch["teacher_index"].unique().tolist()) == {0, 1}
    for group, width in (("teacher_0", 7), ("teacher_1", 7), ("student", 9)):
        seen = policies[group].seen
        assert seen and all(s.shape[-1] == width and s.shape[0] >= 1 for s in seen)
    collector.shutdown()
    env.close()


def test_rows_carry_the_views_the_data_reads_and_zeros_elsewhere():
    collector, env = uniform_collector()
    batch = next(iter(collector)).clone()
    phase, next_phase = batch["phase"], batch["next", "phase"]
    for group, code in (("teacher", 0), ("student", 1)):
        car = batch[group, "occupancy"][..., 0, :, :].flatten(-2).bool().any(-1)
        next_car = batch["next", group, "occupancy"][..., 0, :, :].flatten(-2).bool().any(-1)
        next_state = batch["next", group, "state"].bool().any(-1)
        # Under "next": the view of the agent that acted and of the one that acts next.
        assert torch.equal(next_car, (phase == code) | (next_phase == code))
        assert torch.equal(next_state, next_car)
        assert car[phase == code].all()
    # The root is the previous "next" (no episode ends within this batch).
    assert not batch["next", "done"].any()
    for group in ("teacher", "student"):
        for key in ("state", "occupancy"):
            assert torch.equal(batch[group, key][:, 1:], batch["next", group, key][:, :-1])
    collector.shutdown()
    env.close()


def test_same_seed_gives_the_same_batches():
    batches = []
    for _ in range(2):
        collector, env = uniform_collector(seed=3)
        iterator = iter(collector)
        batches.append([next(iterator).clone() for _ in range(3)])
        collector.shutdown()
        env.close()
    for first, second in zip(*batches):
        assert (first == second).all()


def test_trials_do_not_alias_the_reused_batch():
    collector, env = uniform_collector(batch_turns=16)
    assembler = TrialAssembler(3)
    iterator = iter(collector)
    first = next(iterator)
    trials = assembler.add(first)
    assert trials
    kept = [(t.teacher.clone(), t.student.clone(), t.trace.clone()) for t in trials]
    second = next(iterator)
    assert second is first  # the collector's buffer, overwritten in place
    for trial, (teacher, student, trace) in zip(trials, kept):
        assert (trial.teacher == teacher).all()
        assert (trial.student == student).all()
        assert (trial.trace == trace).all()
    collector.shutdown()
    env.close()


def test_no_curriculum_rows_carry_the_student_view_only():
    collector, env = uniform_collector(curriculum="none", n_teachers=1, goals_per_teacher=2)
    batch = next(iter(collector))
    assert (batch["phase"] == 1).all()
    assert not batch["teacher", "occupancy"].any() and not batch["next", "teacher", "state"].any()
    assert batch["student", "occupancy"][..., 0, :, :].flatten(-2).any(-1).all()
    collector.shutdown()
    env.close()


class TurnCounter(TensorDictModuleBase):
    """Counts its own turns since ``is_init`` in a memory entry; writes the count as throttle."""

    def __init__(self):
        super().__init__()
        self.in_keys, self.out_keys = ["state", "is_init"], ["action", "turns"]

    def forward(self, tensordict):
        previous = tensordict.get("turns", torch.zeros(tensordict.shape[0], dtype=torch.int64))
        turns = torch.where(tensordict["is_init"].reshape(-1), 0, previous + 1)
        action = torch.stack([turns.float() / 100, torch.zeros_like(turns, dtype=torch.float32)], -1)
        return tensordict.update({"action": action, "turns": turns})


def test_is_init_marks_each_agents_first_turn_and_policy_memory_runs_on_between_turns():
    torch.manual_seed(0)
    env = TeacherStudentBatchEnv(3, seed=0, **GAME)
    policy = CurriculumPolicy({"teacher_0": TurnCounter(), "teacher_1": TurnCounter(),
                               "student": TurnCounter()}, n_teachers=2)
    collector = make_collector(env, policy, frames_per_batch=3 * 40)
    batch = next(iter(collector)).clone()
    collector.shutdown()
    for game in range(3):
        rows = batch[game]
        phase, trial = rows["phase"], rows["trial"]
        turn_of_agent = torch.ones(len(rows), dtype=torch.bool)
        turn_of_agent[1:] = (phase[1:] != phase[:-1]) | (trial[1:] != trial[:-1])
        assert torch.equal(rows["is_init"].reshape(-1), turn_of_agent)
        turns = (rows["action"][:, 0] * 100).round().long()
        expected, count = [], -1
        for first in turn_of_agent.tolist():
            count = 0 if first else count + 1
            expected.append(count)
        assert turns.tolist() == expected
    assert 0 < int(batch["is_init"].sum()) < batch.numel()
    assert set(policy.memory_state_dict()) == {"teacher_0", "teacher_1", "student"}
