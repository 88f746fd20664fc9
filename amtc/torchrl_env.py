"""A lean TorchRL env that steps several teacher-student games in lock-step.

TorchRL's generic ``PettingZooWrapper`` steps one game and builds every agent's observation each
turn; ``benchmarks/collection_speed.py`` measures it against this adapter. Here one env step
advances every game by one turn of whichever agent's turn it is, through the games' own AEC API
(``observe``, ``step``, ``rewards``, ``infos``), so a single batched network call per group
serves all games.

Keys of each row (batch ``[num_games]``), at the root (the state an agent acts in) and under
``"next"`` (after its action):

- ``("teacher", "state" | "occupancy")``: the teachers' view (7,) / (2, 75, 75); under ``next``
  on a teacher's last step, the car where it set its goal (its part of the trial is over).
- ``("student", "state" | "occupancy")``: the student's view (9,) / (3, 75, 75); under ``next``
  on the attempt's last step, where the attempt ended (before the next trial starts).
- ``phase`` (0 teacher, 1 student), ``teacher_index`` (acting or goal-setting teacher),
  ``trial`` (index in the episode); ``is_init`` (bool): the acting agent's first turn of the
  trial, where temporally correlated exploration noise starts afresh (TorchRL's ``is_init``
  convention, per agent turn rather than per episode).
- ``trial_done``, ``success``, ``student_reward``, ``teacher_reward``, ``final_distance``: the
  trial's outcome, set on the step that ends it; ``episode_done``: the step ends an episode
  (N * m trials).
- ``action`` (2,): the acting agent's action. ``reward`` is the student's reward; ``done`` /
  ``terminated`` mark where the game must be reset: the end of an episode, or in the
  no-curriculum games the end of each trial (so ``next`` keeps where the attempt ended and the
  reset brings the next goal).

Only the views the data reads are built: under ``next``, the view of the agent that acted and
of the agent that acts next; the root is the previous ``next``, so it holds the acting agent's
view (the one ``phase`` names). Any other view is zeros (in the no-curriculum games the teacher
view always is).

With ``curriculum="none"`` the games are :class:`amtc.goal_env.GoalReachingEnv` s played
``n_trials`` goals per episode (the no-curriculum baseline): every row is a student row.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs import EnvBase

from amtc import teacher_student_v0
from amtc.car import ACTION_HIGH, ACTION_LOW
from amtc.goal_env import GoalReachingEnv
from amtc.raster import MAP_PIXELS

_STUDENT = teacher_student_v0.STUDENT


class _GoalGame:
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


def _spec(num_games: int, device) -> Composite:
    maps = lambda channels: Bounded(  # noqa: E731
        0, 1, shape=(num_games, channels, MAP_PIXELS, MAP_PIXELS), dtype=torch.uint8, device=device
    )
    flag = lambda: Unbounded(shape=(num_games, 1), dtype=torch.bool, device=device)  # noqa: E731
    number = lambda: Unbounded(shape=(num_games, 1), dtype=torch.float32, device=device)  # noqa: E731
    index = lambda: Unbounded(shape=(num_games,), dtype=torch.int64, device=device)  # noqa: E731
    return Composite(
        teacher=Composite(
            state=Unbounded(shape=(num_games, 7), device=device), occupancy=maps(2),
            shape=(num_games,),
        ),
        student=Composite(
            state=Unbounded(shape=(num_games, 9), device=device), occupancy=maps(3),
            shape=(num_games,),
        ),
        phase=index(), teacher_index=index(), trial=index(), is_init=flag(),
        trial_done=flag(), success=flag(), episode_done=flag(),
        student_reward=number(), teacher_reward=number(), final_distance=number(),
        shape=(num_games,),
    )


class TeacherStudentBatchEnv(EnvBase):
    """``num_games`` teacher-student games as one TorchRL env of batch size ``[num_games]``."""

    def __init__(self, num_games: int, curriculum: str = "teachers", seed: int = 0,
                 device: str | torch.device = "cpu", **game_kwargs: Any):
        if num_games < 1:
            raise ValueError(f"num_games must be >= 1, got {num_games}")
        if curriculum not in ("teachers", "random", "none"):
            raise ValueError(f"curriculum must be teachers, random or none, got {curriculum!r}")
        super().__init__(batch_size=torch.Size([num_games]), device=device)
        self.curriculum = curriculum
        if curriculum == "none":
            n_trials = game_kwargs.pop("n_teachers", 1) * game_kwargs.pop("goals_per_teacher", 4)
            game_kwargs.pop("teacher_steps", None)
            game_kwargs.pop("goal_offset", None)
            for key in ("teacher_success_reward", "teacher_failure_reward"):
                game_kwargs.pop(key, None)
            rename = {"student_steps": "max_steps", "student_success_reward": "success_reward",
                      "student_failure_reward": "failure_reward"}
            kwargs = {rename.get(k, k): v for k, v in game_kwargs.items()}
            self.games = [_GoalGame(n_trials, **kwargs) for _ in range(num_games)]
        else:
            self.games = [teacher_student_v0.raw_env(**game_kwargs) for _ in range(num_games)]
        self._seed = seed
        self._resets = 0
        self._restored = False
        self.observation_spec = _spec(num_games, device)
        self.action_spec = Bounded(
            torch.as_tensor(ACTION_LOW).expand(num_games, 2),
            torch.as_tensor(ACTION_HIGH).expand(num_games, 2),
            shape=(num_games, 2), dtype=torch.float32, device=device,
        )
        self.reward_spec = Unbounded(shape=(num_games, 1), device=device)
        self._rows: list[dict[str, Any]] = [{} for _ in range(num_games)]

    # Game access ----------------------------------------------------------------------------

    def _observe(self, index: int, phases: set[int]) -> dict[str, Any]:
        """The row of one game as it stands now (outcome fields neutral).

        Only the views of ``phases`` (0 teacher, 1 student) are observed; the other is ``None``
        (zeros in the batch): observing both every turn cost about 25 us a turn, for maps that
        nothing reads.
        """
        game = self.games[index]
        if self.curriculum == "none":
            student = game.observation
            teacher = None
            phase, teacher_index = 1, 0
        else:
            phase, teacher_index = game.phase, game.teacher_index
            teacher = game.observe(game.teachers[teacher_index]) if 0 in phases else None
            student = game.observe(_STUDENT) if 1 in phases else None
        return {
            "teacher": teacher, "student": student, "phase": phase,
            "teacher_index": teacher_index, "trial": game.trial, "is_init": game.phase_step == 0,
            "trial_done": False, "success": False, "episode_done": False, "student_reward": 0.0,
            "teacher_reward": 0.0, "final_distance": 0.0,
        }

    def _reset_game(self, index: int) -> None:
        game = self.games[index]
        if self.curriculum == "none" and 0 < game.trial < game.n_trials:
            game.next_trial()
        else:
            game.reset(seed=self._seed + 1_000_003 * index + self._resets)
            self._resets += 1
        self._rows[index] = self._observe(index, {1 if self.curriculum == "none" else game.phase})

    def _step_game(self, index: int, action: np.ndarray) -> tuple[dict[str, Any], bool]:
        """The game's row after one turn, and whether the TorchRL episode ends (a reset is due).

        In the no-curriculum games every trial is a TorchRL episode of its own, so the reset
        brings the next goal while ``next`` keeps where the attempt ended.
        """
        game = self.games[index]
        if self.curriculum == "none":
            outcome = game.step(action)
            row = self._observe(index, {1})
            row.update(trial_done=outcome["trial_done"], success=outcome["success"],
                       student_reward=outcome["student_reward"], final_distance=outcome["distance"],
                       episode_done=game.episode_over)
            return row, outcome["trial_done"]
        acted = game.phase
        teacher = game.teachers[game.teacher_index]
        game.step(action)
        info = game.infos[_STUDENT] if game.agents else {}
        row = self._observe(index, {acted, game.phase})
        if info.get("trial_done", False):
            row.update(
                trial_done=True, success=info["success"],
                student_reward=float(game.rewards[_STUDENT]),
                teacher_reward=float(game.rewards[teacher]),
                final_distance=info["distance"],
            )
        episode_over = all(game.terminations.values())
        row["episode_done"] = episode_over
        return row, episode_over

    # TorchRL --------------------------------------------------------------------------------

    def _stack(self, done: list[bool] | None = None) -> TensorDict:
        """The rows as one TensorDict, with ``reward`` / ``done`` / ``terminated`` from ``done``.

        Each column is filled into one new array (a view that is ``None`` stays zeros), with
        no per-row tensors, and the TensorDict is built once, on the env's device (a nested
        build or a ``.to`` pass costs several times more). The arrays are new each step: the
        collector keeps every step's tensors until it stacks the batch.
        """
        rows = self._rows
        n = len(rows)
        views = {}
        for group, size, channels in (("teacher", 7, 2), ("student", 9, 3)):
            state = np.zeros((n, size), np.float32)
            occupancy = np.zeros((n, channels, MAP_PIXELS, MAP_PIXELS), np.uint8)
            for i, row in enumerate(rows):
                view = row[group]
                if view is not None:
                    state[i] = view["state"]
                    occupancy[i] = view["occupancy"]
            views[group] = {"state": torch.from_numpy(state), "occupancy": torch.from_numpy(occupancy)}
        index = torch.tensor([(r["phase"], r["teacher_index"], r["trial"]) for r in rows],
                             dtype=torch.int64)
        flags = torch.tensor([(r["trial_done"], r["success"], r["episode_done"], r["is_init"])
                              for r in rows], dtype=torch.bool)
        numbers = torch.tensor([(r["student_reward"], r["teacher_reward"], r["final_distance"])
                                for r in rows], dtype=torch.float32)
        done_flags = torch.tensor([False] * n if done is None else done, dtype=torch.bool).reshape(n, 1)
        td = TensorDict(
            {
                **views,
                "phase": index[:, 0], "teacher_index": index[:, 1], "trial": index[:, 2],
                "trial_done": flags[:, 0:1], "success": flags[:, 1:2], "episode_done": flags[:, 2:3],
                "is_init": flags[:, 3:4],
                "student_reward": numbers[:, 0:1], "teacher_reward": numbers[:, 1:2],
                "final_distance": numbers[:, 2:3],
                "done": done_flags, "terminated": done_flags.clone(),
            },
            batch_size=[n], device=self.device,
        )
        if done is not None:
            td.set("reward", numbers[:, 0:1].clone())
        return td

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDict:
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict["_reset"].reshape(-1).tolist()
        if mask is None and self._restored:
            self._restored = False
            mask = [False] * len(self.games)
        for index in range(len(self.games)):
            if mask is None or mask[index]:
                self._reset_game(index)
        return self._stack()

    def _step(self, tensordict: TensorDictBase) -> TensorDict:
        actions = tensordict["action"].detach().cpu().numpy()
        done = []
        for index in range(len(self.games)):
            row, episode_over = self._step_game(index, actions[index])
            self._rows[index] = row
            done.append(episode_over)
        return self._stack(done)

    def state_dict(self) -> dict:
        """Every game mid-episode and the rows they last produced, for an exact resume."""
        return {"games": [game.state_dict() for game in self.games], "rows": self._rows,
                "seed": self._seed, "resets": self._resets}

    def load_state_dict(self, state: dict) -> None:
        """Continue from :meth:`state_dict`: the next full reset hands back the saved rows
        instead of starting new episodes, so a new collector picks up where the old one was."""
        if len(state["games"]) != len(self.games):
            raise ValueError(f"saved env has {len(state['games'])} games, this one {len(self.games)}")
        for game, saved in zip(self.games, state["games"]):
            game.load_state_dict(saved)
        self._rows = state["rows"]
        self._seed, self._resets = state["seed"], state["resets"]
        self._restored = True

    def _set_seed(self, seed: int | None) -> None:
        self._seed = 0 if seed is None else int(seed)
        self._resets = 0

    def close(self, *, raise_if_closed: bool = True) -> None:
        for game in self.games:
            game.close()
        super().close(raise_if_closed=raise_if_closed)
