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
  ``trial`` (index in the episode).
- ``trial_done``, ``success``, ``student_reward``, ``teacher_reward``, ``final_distance``: the
  trial's outcome, set on the step that ends it.
- ``action`` (2,): the acting agent's action. ``reward`` is the student's reward; ``done`` /
  ``terminated`` mark the end of an episode (N * m trials), after which the game is reset.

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

    def reset(self, seed: int | None = None) -> None:
        self.trial = 0
        self.observation, _ = self.env.reset(seed=seed)

    def step(self, action: np.ndarray) -> dict[str, Any]:
        observation, reward, terminated, truncated, info = self.env.step(action)
        outcome = {"trial_done": terminated or truncated, "success": terminated,
                   "student_reward": float(reward), "distance": info["distance"]}
        self.final_observation = observation
        if terminated or truncated:
            self.trial += 1
            if self.trial < self.n_trials:
                self.observation, _ = self.env.reset()
        else:
            self.observation = observation
        return outcome

    @property
    def episode_over(self) -> bool:
        return self.trial >= self.n_trials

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
        phase=index(), teacher_index=index(), trial=index(),
        trial_done=flag(), success=flag(),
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
        self.observation_spec = _spec(num_games, device)
        self.action_spec = Bounded(
            torch.as_tensor(ACTION_LOW).expand(num_games, 2),
            torch.as_tensor(ACTION_HIGH).expand(num_games, 2),
            shape=(num_games, 2), dtype=torch.float32, device=device,
        )
        self.reward_spec = Unbounded(shape=(num_games, 1), device=device)
        self._rows: list[dict[str, Any]] = [{} for _ in range(num_games)]

    # Game access ----------------------------------------------------------------------------

    def _observe(self, index: int) -> dict[str, Any]:
        """The row of one game as it stands now (outcome fields neutral)."""
        game = self.games[index]
        if self.curriculum == "none":
            student = game.observation
            teacher = {"state": student["state"][:7], "occupancy": student["occupancy"][:2]}
            phase, teacher_index = 1, 0
        else:
            teacher = game.observe(game.teachers[game.teacher_index])
            student = game.observe(_STUDENT)
            phase, teacher_index = game.phase, game.teacher_index
        return {
            "teacher": teacher, "student": student, "phase": phase,
            "teacher_index": teacher_index, "trial": game.trial,
            "trial_done": False, "success": False, "student_reward": 0.0,
            "teacher_reward": 0.0, "final_distance": 0.0,
        }

    def _reset_game(self, index: int) -> None:
        game = self.games[index]
        game.reset(seed=self._seed + 1_000_003 * index + self._resets)
        self._resets += 1
        self._rows[index] = self._observe(index)

    def _step_game(self, index: int, action: np.ndarray) -> tuple[dict[str, Any], bool]:
        game = self.games[index]
        if self.curriculum == "none":
            outcome = game.step(action)
            row = self._observe(index)
            if outcome["trial_done"]:
                final = game.final_observation
                row["student"] = final
                row["teacher"] = {"state": final["state"][:7], "occupancy": final["occupancy"][:2]}
            row.update(trial_done=outcome["trial_done"], success=outcome["success"],
                       student_reward=outcome["student_reward"], final_distance=outcome["distance"])
            return row, game.episode_over
        teacher = game.teachers[game.teacher_index]
        game.step(action)
        info = game.infos[_STUDENT] if game.agents else {}
        row = self._observe(index)
        if info.get("trial_done", False):
            row.update(
                trial_done=True, success=info["success"],
                student_reward=float(game.rewards[_STUDENT]),
                teacher_reward=float(game.rewards[teacher]),
                final_distance=info["distance"],
            )
        episode_over = all(game.terminations.values())
        return row, episode_over

    # TorchRL --------------------------------------------------------------------------------

    def _stack(self) -> TensorDict:
        rows = self._rows
        def column(key, dtype, group=None):
            values = [row[group][key] if group else row[key] for row in rows]
            return torch.as_tensor(np.stack(values) if group else np.asarray(values), dtype=dtype)
        n = len(rows)
        td = TensorDict(
            {
                "teacher": {"state": column("state", torch.float32, "teacher"),
                            "occupancy": column("occupancy", torch.uint8, "teacher")},
                "student": {"state": column("state", torch.float32, "student"),
                            "occupancy": column("occupancy", torch.uint8, "student")},
                "phase": column("phase", torch.int64),
                "teacher_index": column("teacher_index", torch.int64),
                "trial": column("trial", torch.int64),
                "trial_done": column("trial_done", torch.bool).reshape(n, 1),
                "success": column("success", torch.bool).reshape(n, 1),
                "student_reward": column("student_reward", torch.float32).reshape(n, 1),
                "teacher_reward": column("teacher_reward", torch.float32).reshape(n, 1),
                "final_distance": column("final_distance", torch.float32).reshape(n, 1),
            },
            batch_size=[n],
        )
        return td.to(self.device) if self.device is not None else td

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDict:
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict["_reset"].reshape(-1).tolist()
        for index in range(len(self.games)):
            if mask is None or mask[index]:
                self._reset_game(index)
        td = self._stack()
        done = torch.zeros(len(self.games), 1, dtype=torch.bool, device=self.device)
        td.update({"done": done, "terminated": done.clone()})
        return td

    def _step(self, tensordict: TensorDictBase) -> TensorDict:
        actions = tensordict["action"].detach().cpu().numpy()
        done = []
        for index in range(len(self.games)):
            row, episode_over = self._step_game(index, actions[index])
            self._rows[index] = row
            done.append(episode_over)
        td = self._stack()
        done_tensor = torch.tensor(done, dtype=torch.bool, device=self.device).reshape(-1, 1)
        td.update({"reward": td["student_reward"].clone(), "done": done_tensor,
                   "terminated": done_tensor.clone()})
        return td

    def _set_seed(self, seed: int | None) -> None:
        self._seed = 0 if seed is None else int(seed)
        self._resets = 0

    def close(self, *, raise_if_closed: bool = True) -> None:
        for game in self.games:
            game.close()
        super().close(raise_if_closed=raise_if_closed)
