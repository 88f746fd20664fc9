"""The games behind :class:`amtc.rollout.batch_env.TeacherStudentBatchEnv`, in this process or another.

A :class:`GameShard` holds some of the batch's games. One turn of each becomes a row: a dict of
numbers (see :mod:`amtc.rollout.batch_env`) whose ``"teacher"`` / ``"student"`` entries say whether
that view was observed, the views themselves being written into the batch's view arrays
(:func:`view_arrays`) at the game's index. A :class:`GameShardProcess` runs a shard in a child
process: PyBullet holds the GIL while it steps, so threads cannot overlap the physics, but a
second process can step half the games on the second core while this one steps the other half
(``collector.processes``). Its view arrays live in memory shared with the child, so only the
small rows cross the pipe.

Both have the same two-part calls, ``send(method, *args)`` then ``receive()``, so the env starts
every worker before it steps its own shard. What a shard computes does not depend on where it
runs: seeds come from the env, and rows, actions, views and game states reach the env unchanged,
so a run gives the same numbers with any number of processes.
"""

from __future__ import annotations

import mmap
import os
import signal
import socket
import subprocess
import sys
import tempfile
import traceback
import weakref
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from amtc.envs import teacher_student_v0
from amtc.envs.goal_reaching import GoalReachingEnv
from amtc.envs.rules import NO_CURRICULUM, STUDENT_PHASE, TEACHER_PHASE
from amtc.envs.worlds import WorldSpec, import_world_module, world_sources, world_spec
from amtc.rollout.rows import Views, slice_views, turn_row, view_arrays, view_bytes

STUDENT = teacher_student_v0.STUDENT


class Turn(NamedTuple):
    """The turn a game is about to play: its phase, the trial's teacher, the trial, and whether
    it is the acting agent's first turn of the trial."""

    phase: int
    teacher_index: int
    trial: int
    is_init: bool


def next_turn(game: teacher_student_v0.raw_env) -> Turn:
    """The turn to come, from the game's AEC API alone: whose turn it is (``agent_selection``) and
    the info of the turn just played (after ``reset``, the info of the first turn).

    Once the episode is over, the last turn played.
    """
    played = game.infos[STUDENT]
    if played["phase_step"] == 0:
        return Turn(played["phase"], played["teacher"], played["trial"], True)
    if all(game.terminations.values()):
        return Turn(played["phase"], played["teacher"], played["trial"], False)
    if game.agent_selection == STUDENT:
        return Turn(STUDENT_PHASE, played["teacher"], played["trial"], played["phase"] != STUDENT_PHASE)
    teacher = game.teachers.index(game.agent_selection)
    if played["trial_done"]:
        return Turn(TEACHER_PHASE, teacher, played["trial"] + 1, True)
    return Turn(TEACHER_PHASE, teacher, played["trial"], False)

NEXT_TRIAL = "next trial"
"""A reset request of a no-curriculum game between two goals of an episode (no new seed)."""


class GoalGame:
    """The no-curriculum game: ``n_trials`` random goals of the single-agent env per episode."""

    def __init__(self, n_trials: int, **kwargs: Any):
        self.env = GoalReachingEnv(**kwargs)
        self.n_trials = n_trials
        self.teachers: list[str] = []
        self.trial = 0

    def reset(self, seed: int | None = None) -> None:
        self.trial = 0
        self.observation, _ = self.env.reset(seed=seed)

    def next_trial(self) -> None:
        """A new goal (and start) from the env's generator: the next trial of the episode."""
        self.observation, _ = self.env.reset()

    def step(self, action: np.ndarray) -> dict[str, Any]:
        """One step; after the last step of a trial, ``observation`` is where it ended."""
        self.observation, reward, terminated, truncated, info = self.env.step(action)
        if terminated or truncated:
            self.trial += 1
        return {"trial_done": terminated or truncated, "success": terminated,
                "student_reward": float(reward), "distance": info["distance"]}

    @property
    def episode_over(self) -> bool:
        return self.trial >= self.n_trials

    @property
    def phase_step(self) -> int:
        """Steps taken in the current trial (every step is the student's)."""
        return self.env.world.steps

    def state_dict(self) -> dict:
        return {"env": self.env.state_dict(), "trial": self.trial, "observation": self.observation}

    def load_state_dict(self, state: dict) -> None:
        self.env.load_state_dict(state["env"])
        self.trial = state["trial"]
        self.observation = state["observation"]

    def close(self) -> None:
        self.env.close()


def game_world(game_kwargs: dict[str, Any]) -> WorldSpec:
    """The spec of the world the games of ``game_kwargs`` play in."""
    return world_spec(game_kwargs.get("world", "car"), game_kwargs.get("maze", "UMaze"))


def no_curriculum_kwargs(game_kwargs: dict[str, Any]) -> tuple[int, dict[str, Any]]:
    """(goals per episode, ``GoalReachingEnv`` arguments) from the teacher-student game's arguments."""
    kwargs = dict(game_kwargs)
    n_trials = kwargs.pop("n_teachers", 1) * kwargs.pop("goals_per_teacher", 4)
    for key in ("teacher_steps", "goal_offset", "teacher_success_reward", "teacher_failure_reward", "start_noise"):
        kwargs.pop(key, None)
    rename = {"student_steps": "max_steps", "student_success_reward": "success_reward",
              "student_failure_reward": "failure_reward"}
    return n_trials, {rename.get(k, k): v for k, v in kwargs.items()}


class GameShard:
    """``count`` games (teacher-student AEC games, or :class:`GoalGame` when ``curriculum`` is
    "none") and the rows they produce; their views go to ``views`` (arrays of ``count`` rows)."""

    def __init__(self, count: int, curriculum: str, game_kwargs: dict[str, Any], views: Views):
        self.curriculum = curriculum
        self.views = views
        if curriculum == NO_CURRICULUM:
            n_trials, kwargs = no_curriculum_kwargs(game_kwargs)
            self.games = [GoalGame(n_trials, **kwargs) for _ in range(count)]
        else:
            self.games = [teacher_student_v0.raw_env(**game_kwargs) for _ in range(count)]
        self._result: tuple[str, Any] | None = None

    def _observe(self, index: int, turn: Turn, phases: set[int]) -> dict[str, Any]:
        """The row of one game before ``turn`` is played (outcome fields neutral), its views
        written out.

        Only the views of ``phases`` are observed; the other is marked unobserved (zeros in the
        batch): observing both every turn cost about 25 us a turn, for maps that nothing reads.
        """
        game = self.games[index]
        if self.curriculum == NO_CURRICULUM:
            student, teacher = game.observation, None
        else:
            teacher = game.observe(game.teachers[turn.teacher_index]) if TEACHER_PHASE in phases else None
            student = game.observe(STUDENT) if STUDENT_PHASE in phases else None
        for group, view in (("teacher", teacher), ("student", student)):
            if view is not None:
                self.views[group]["state"][index] = view["state"]
                self.views[group]["occupancy"][index] = view["occupancy"]
        return turn_row(turn, teacher_observed=teacher is not None, student_observed=student is not None)

    def _turn(self, index: int) -> Turn:
        """The turn a game is about to play, read from its public API."""
        game = self.games[index]
        if self.curriculum == NO_CURRICULUM:
            return Turn(STUDENT_PHASE, 0, game.trial, game.phase_step == 0)
        return next_turn(game)

    def reset(self, requests: list[int | str | None]) -> list[dict[str, Any] | None]:
        """Per game: ``None`` leaves it, an int resets it with that seed, :data:`NEXT_TRIAL` moves
        a no-curriculum game to its next goal. Returns the new rows (``None`` where left)."""
        rows: list[dict[str, Any] | None] = []
        for index, request in enumerate(requests):
            if request is None:
                rows.append(None)
                continue
            game = self.games[index]
            if request == NEXT_TRIAL:
                game.next_trial()
            else:
                game.reset(seed=request)
            turn = self._turn(index)
            rows.append(self._observe(index, turn, {turn.phase}))
        return rows

    def _step_game(self, index: int, action: np.ndarray) -> tuple[dict[str, Any], bool]:
        """The game's row after one turn, and whether the TorchRL episode ends (a reset is due).

        In the no-curriculum games every trial is a TorchRL episode of its own, so the reset
        brings the next goal while ``next`` keeps where the attempt ended.
        """
        game = self.games[index]
        if self.curriculum == NO_CURRICULUM:
            outcome = game.step(action)
            row = self._observe(index, self._turn(index), {STUDENT_PHASE})
            row.update(trial_done=outcome["trial_done"], success=outcome["success"],
                       student_reward=outcome["student_reward"], final_distance=outcome["distance"],
                       episode_done=game.episode_over)
            return row, outcome["trial_done"]
        game.step(action)
        played = game.infos[STUDENT]
        turn = self._turn(index)
        row = self._observe(index, turn, {played["phase"], turn.phase})
        if played["trial_done"]:
            row.update(
                trial_done=True, success=played["success"],
                student_reward=float(game.rewards[STUDENT]),
                teacher_reward=float(game.rewards[game.teachers[played["teacher"]]]),
                final_distance=played["distance"],
            )
        episode_over = all(game.terminations.values())
        row["episode_done"] = episode_over
        return row, episode_over

    def step(self, actions: np.ndarray) -> tuple[list[dict[str, Any]], list[bool]]:
        """One turn of every game (``actions`` [count, 2]): the rows, and where a reset is due."""
        rows, done = [], []
        for index, action in enumerate(actions):
            row, episode_over = self._step_game(index, action)
            rows.append(row)
            done.append(episode_over)
        return rows, done

    def state_dict(self) -> list[dict]:
        return [game.state_dict() for game in self.games]

    def load_state_dict(self, states: list[dict]) -> None:
        for game, state in zip(self.games, states):
            game.load_state_dict(state)

    def close(self) -> None:
        for game in self.games:
            game.close()

    # The two-part call of GameShardProcess, run here at once; an error is raised by receive().

    def send(self, method: str, *args: Any) -> None:
        try:
            self._result = ("ok", getattr(self, method)(*args))
        except Exception as error:  # noqa: BLE001 - raised by receive(), as a child's would be
            self._result = ("error", error)

    def receive(self) -> Any:
        (status, value), self._result = self._result, None
        if status == "error":
            raise value
        return value


def _serve(connection: Connection, memory_fd: int) -> None:
    """The child process: build the shard from the first message (its views in the shared
    memory of file descriptor ``memory_fd``), then answer calls until ``close`` or the pipe ends.

    SIGINT, SIGTERM and SIGHUP are ignored: Ctrl-C, a scheduler's time limit and a closed
    terminal reach the whole process group, and the parent, which saves a checkpoint on each of
    them, still needs the games' states. The child ends when the parent closes the pipe.
    """
    for number in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(number, signal.SIG_IGN)
    try:
        count, curriculum, game_kwargs, num_games, start, imports = connection.recv()
        for target in imports:
            import_world_module(target)
        spec = game_world(game_kwargs)
        memory = mmap.mmap(memory_fd, view_bytes(num_games, spec))
        views = slice_views(view_arrays(num_games, memory, spec), start, start + count)
        shard = GameShard(count, curriculum, game_kwargs, views)
    except Exception as error:  # noqa: BLE001 - handed to the parent, which raises it
        _send_error(connection, error)
        return
    connection.send(("ok", None))
    while True:
        try:
            method, args = connection.recv()
        except EOFError:
            break
        try:
            connection.send(("ok", getattr(shard, method)(*args)))
        except Exception as error:  # noqa: BLE001 - handed to the parent, which raises it
            _send_error(connection, error)
        if method == "close":
            break
    connection.close()


def _send_error(connection: Connection, error: Exception) -> None:
    """Hand an exception to the parent with the child's traceback as a note (or, if it cannot be
    pickled, a RuntimeError that names it)."""
    where = "raised in the game worker process:\n" + traceback.format_exc()
    error.add_note(where)
    try:
        connection.send(("error", error))
    except Exception:  # noqa: BLE001 - an exception that does not pickle
        connection.send(("error", RuntimeError(f"{error!r} {where}")))


def _stop(process: subprocess.Popen, connection: Connection) -> None:
    connection.close()
    try:
        process.wait(timeout=5)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()


def shared_memory(size: int) -> tuple[mmap.mmap, int]:
    """``size`` bytes of memory and a file descriptor a child process can map them with.

    The backing file (in /dev/shm where there is one) is unlinked at once, so nothing is left
    behind however the processes end.
    """
    directory = "/dev/shm" if os.path.isdir("/dev/shm") else None
    fd, path = tempfile.mkstemp(prefix="amtc-views-", dir=directory)
    os.unlink(path)
    os.ftruncate(fd, size)
    return mmap.mmap(fd, size), fd


class GameShardProcess:
    """A :class:`GameShard` of games ``start .. start + count`` in a child process.

    ``memory_fd`` is shared memory holding :func:`view_arrays` for all ``num_games`` games (from
    :func:`shared_memory`); the child writes its games' views there. The child is a fresh
    interpreter (``python -m amtc.rollout.shards``) joined by a socket pair: unlike
    multiprocessing's spawn, it does not re-import the caller's main script, so any script can
    use it without an ``if __name__ == "__main__"`` guard, and no PyBullet or torch state is
    copied into it.
    """

    def __init__(self, count: int, curriculum: str, game_kwargs: dict[str, Any], *,
                 num_games: int, start: int, memory_fd: int):
        if os.name != "posix":
            raise RuntimeError("collector.processes > 1 needs a POSIX system (Linux, macOS): the game "
                               "worker inherits its socket and shared memory as file descriptors")
        imports = world_sources([game_kwargs.get("world", "car")])  # before the child: a script's world is refused
        ours, theirs = socket.socketpair()
        package_root = str(Path(__file__).resolve().parent.parent)
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [package_root, env.get("PYTHONPATH")]))
        with theirs:
            self._process = subprocess.Popen(
                [sys.executable, "-m", "amtc.rollout.shards", str(theirs.fileno()), str(memory_fd)],
                pass_fds=[theirs.fileno(), memory_fd], env=env,
            )
        self._connection = Connection(ours.detach())
        self._finalizer = weakref.finalize(self, _stop, self._process, self._connection)
        self._connection.send((count, curriculum, game_kwargs, num_games, start, imports))
        self.receive()

    def send(self, method: str, *args: Any) -> None:
        try:
            self._connection.send((method, args))
        except OSError as error:
            raise self._exited() from error

    def receive(self) -> Any:
        try:
            status, value = self._connection.recv()
        except (EOFError, OSError) as error:
            raise self._exited() from error
        if status == "error":
            raise value
        return value

    def _exited(self) -> RuntimeError:
        try:
            code = self._process.wait(timeout=1)
        except subprocess.TimeoutExpired:
            code = None
        return RuntimeError(f"the game worker process {self._process.pid} exited (exit code {code})")

    def close(self) -> None:
        if self._process.poll() is None:
            try:
                self.send("close")
                self.receive()
            except (RuntimeError, OSError):
                pass
        self._finalizer()


if __name__ == "__main__":
    _serve(Connection(int(sys.argv[1])), int(sys.argv[2]))
