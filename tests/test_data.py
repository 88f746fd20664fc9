import io

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from uniform_policy import uniform_curriculum_policy

from amtc.experiment.builders import make_buffers, replay_bytes
from amtc.learning.replay import buffer_state_dict, load_buffer_state_dict, make_buffer, pack_maps, unpack_maps
from amtc.learning.trials import TrialAssembler
from amtc.rollout.batch_env import TeacherStudentBatchEnv
from amtc.rollout.collector import make_collector
from amtc.runs.config import load_config


def collect_trials(curriculum="teachers", batches=4, **game):
    torch.manual_seed(0)
    env = TeacherStudentBatchEnv(3, curriculum=curriculum, seed=0, layout="empty", **game)
    collector = make_collector(env, uniform_curriculum_policy(env.n_teachers), frames_per_batch=3 * 16)
    assembler = TrialAssembler(3)
    trials = []
    for index, batch in enumerate(collector):
        trials.extend(assembler.add(batch))
        if index + 1 == batches:
            break
    collector.shutdown()
    env.close()
    return trials


def test_teacher_reward_lands_on_its_final_terminal_transition():
    trials = collect_trials(n_teachers=2, goals_per_teacher=1, teacher_steps=12, student_steps=9)
    assert len(trials) >= 4
    for trial in trials:
        teacher = trial.teacher
        assert teacher.shape == (12,)
        rewards = teacher["next", "reward"].reshape(-1)
        assert rewards[-1].item() == trial.record.teacher_reward
        assert rewards[-1].item() == (-5.0 if trial.record.success else 5.0)
        assert torch.all(rewards[:-1] == 0)
        terminated = teacher["next", "terminated"].reshape(-1)
        assert terminated[-1] and not terminated[:-1].any()
        assert not teacher["next", "truncated"].any()


def test_student_success_is_terminal_and_time_out_is_truncated():
    trials = collect_trials(n_teachers=1, goals_per_teacher=4, teacher_steps=40, student_steps=9, batches=6)
    outcomes = set()
    for trial in trials:
        student = trial.student
        last_terminated = bool(student["next", "terminated"][-1])
        last_truncated = bool(student["next", "truncated"][-1])
        outcomes.add(trial.record.success)
        assert last_terminated == trial.record.success
        assert last_truncated == (not trial.record.success)
        assert trial.record.success or student.shape == (9,)
        assert not student["next", "done"][:-1].any()
        assert student["next", "reward"][-1].item() == (5.0 if trial.record.success else 0.0)
        assert torch.all(student["teacher_index"] == trial.record.teacher_index)
        # The student starts where the teacher started: exact reset.
        assert torch.equal(student["state"][0, :7], trial.teacher["state"][0])
        assert torch.equal(student["occupancy"][0, :2], trial.teacher["occupancy"][0])
    assert outcomes == {True, False}


def test_trace_is_the_teachers_path_relabelled_with_its_goal():
    trials = collect_trials(n_teachers=1, goals_per_teacher=2, teacher_steps=12, student_steps=9)
    for trial in trials:
        goal = trial.student["state"][0, 7:9]
        assert torch.equal(trial.trace["action"], trial.teacher["action"])
        assert torch.equal(trial.trace["state"][:, :7], trial.teacher["state"])
        assert torch.all(trial.trace["state"][:, 7:9] == goal)
        assert torch.equal(trial.trace["occupancy"][:, :2], trial.teacher["occupancy"])
        assert torch.all(trial.trace["occupancy"][:, 2] == trial.student["occupancy"][0, 2])
        # The goal is where the teacher's last action left the car.
        final = trial.teacher["next", "state"][-1, :2]
        assert torch.allclose(final, goal)


def test_no_curriculum_games_give_student_trials_only():
    trials = collect_trials("none", n_teachers=1, goals_per_teacher=2, student_steps=9)
    assert len(trials) >= 6 and all(t.teacher is None and t.trace is None for t in trials)
    for trial in trials:
        assert trial.record.goal_distance > 1.0
        goals = trial.student["state"][:, 7:9]
        assert torch.all(goals == goals[0]), "every row of a trial sees that trial's goal"
        assert torch.all(trial.student["next", "state"][:, 7:9] == goals[0])
        steps = trial.student.shape[0]
        assert steps == 9 or trial.record.success


@pytest.mark.parametrize("filled", [6, 13])
def test_buffer_checkpoint_keeps_only_filled_rows_and_restores_exactly(filled):
    def rows(values):
        return TensorDict({"x": values.unsqueeze(-1), "next": {"y": values.unsqueeze(-1).expand(-1, 2)}},
                          batch_size=[len(values)])

    original = make_buffer(10, 4)
    original.extend(rows(torch.arange(float(filled))))
    state = buffer_state_dict(original)
    assert state["_storage"]["_storage"]["x"].shape[0] == min(filled, 10)
    restored = make_buffer(10, 4)
    load_buffer_state_dict(restored, state)
    for buffer in (original, restored):
        buffer.extend(rows(torch.full((3,), 99.0)))
    assert len(original) == len(restored)
    assert torch.equal(original[: len(original)]["x"], restored[: len(restored)]["x"])
    assert torch.equal(original[: len(original)]["next", "y"], restored[: len(restored)]["next", "y"])


def test_buffer_checkpoint_packs_binary_maps_and_keeps_other_bytes():
    generator = torch.Generator().manual_seed(0)
    maps = (torch.rand(12, 3, 75, 75, generator=generator) < 0.3).to(torch.uint8)
    counts = torch.randint(0, 255, (12, 4), generator=generator).to(torch.uint8)
    original = make_buffer(20, 4)
    original.extend(TensorDict({"occupancy": maps, "counts": counts, "next": {"occupancy": maps.flip(0)}},
                               batch_size=[12]))
    state = buffer_state_dict(original)
    packed = state["_storage"]["_storage"]["occupancy"]
    assert isinstance(packed, dict) and packed["packed_bits"].numel() == -(-maps.numel() // 8)
    assert torch.equal(state["_storage"]["_storage"]["counts"], counts)
    restored = make_buffer(20, 4)
    load_buffer_state_dict(restored, state)
    for key in ("occupancy", "counts", ("next", "occupancy")):
        assert torch.equal(restored[:12][key], original[:12][key])
        assert restored[:12][key].dtype == torch.uint8


def _map_transitions(n, seed=0):
    generator = torch.Generator().manual_seed(seed)
    maps = (torch.rand(n, 3, 75, 75, generator=generator) < 0.3).to(torch.uint8)
    return TensorDict({"occupancy": maps, "state": torch.arange(float(n)).unsqueeze(-1),
                       "next": {"occupancy": maps.roll(1, 0)}}, batch_size=[n])


def test_packed_maps_are_np_packbits_and_unpack_to_the_same_maps():
    maps = _map_transitions(5)["occupancy"]
    packed = pack_maps(maps)
    assert packed.shape == (5, 3, 704)
    assert np.array_equal(packed.numpy(), np.packbits(maps.reshape(5, 3, -1).numpy(), axis=-1))
    assert torch.equal(unpack_maps(packed, 75, 75), maps)
    with pytest.raises(ValueError, match="only 0 and 1"):
        pack_maps(maps * 2)
    with pytest.raises(ValueError, match="packed maps of 75 x 75"):
        unpack_maps(maps, 75, 75)


def test_a_packing_buffer_stores_an_eighth_and_samples_what_a_plain_buffer_samples():
    data = _map_transitions(40)
    plain, packed = make_buffer(64, 16), make_buffer(64, 16, packed_maps=True)
    plain.extend(data)
    packed.extend(data)
    assert torch.equal(data["next", "occupancy"], _map_transitions(40)["next", "occupancy"])
    stored = packed.storage._storage
    assert stored["occupancy"].shape == (64, 3, 704) and stored["next", "occupancy"].shape == (64, 3, 704)
    for seed in range(3):
        torch.manual_seed(seed)
        expected = plain.sample()
        torch.manual_seed(seed)
        got = packed.sample()
        for key in ("state", "occupancy", ("next", "occupancy")):
            assert torch.equal(got[key], expected[key]) and got[key].dtype == expected[key].dtype
    assert torch.equal(packed[:40]["occupancy"], data["occupancy"])


def test_a_packing_buffer_resumes_from_its_checkpoint_and_from_one_with_whole_maps():
    data = _map_transitions(12)
    whole, packed = make_buffer(20, 4), make_buffer(20, 4, packed_maps=True)
    whole.extend(data)
    packed.extend(data)
    for state in (buffer_state_dict(packed), buffer_state_dict(whole)):
        restored = make_buffer(20, 4, packed_maps=True)
        load_buffer_state_dict(restored, state)
        assert restored.storage._storage["occupancy"].shape == (20, 3, 704)
        for key in ("occupancy", ("next", "occupancy")):
            assert torch.equal(restored[:12][key], data[key])


def test_runs_whose_networks_read_maps_pack_them_in_replay():
    for preset, packs in (("cpu-random", True), ("default", False)):
        config = load_config(preset)
        buffers = make_buffers(config)
        trial = _map_transitions(3)
        maps = trial["occupancy"] if packs else torch.zeros(3, 3, 1, 1, dtype=torch.uint8)
        trial.set("occupancy", maps)
        trial.set(("next", "occupancy"), maps)
        buffers["student"].extend(trial)
        assert buffers["student"].storage._storage["occupancy"].shape[1:] == ((3, 704) if packs else (3, 1, 1))
        assert torch.equal(buffers["student"][:3]["occupancy"], maps)
    assert replay_bytes(load_config("cpu-random"), buffers) < 2.5e9


def test_a_buffer_checkpoint_on_disk_holds_only_its_filled_rows():
    """``torch.save`` of a slice writes the whole storage under it: a checkpoint of 60 rows of a
    100,000-row buffer must not take the 100,000 rows' bytes."""
    buffer = make_buffer(100_000, 4)
    buffer.extend(TensorDict({"state": torch.ones(60, 6), "next": {"state": torch.ones(60, 6)},
                              "occupancy": torch.ones(60, 3, 1, 1, dtype=torch.uint8) * 7}, batch_size=[60]))
    saved = io.BytesIO()
    torch.save(buffer_state_dict(buffer), saved)
    assert saved.tell() < 60 * (6 + 6 + 3) * 4 + 20_000, saved.tell()
