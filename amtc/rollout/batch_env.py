"""A lean TorchRL env that steps several teacher-student games in lock-step.

TorchRL's generic ``PettingZooWrapper`` steps one game and builds every agent's observation each
turn; ``benchmarks/speed/collection_speed.py`` measures it against this adapter. Here one env step
advances every game by one turn of whichever agent's turn it is, through the games' own AEC API
(``observe``, ``step``, ``rewards``, ``infos``), so a single batched network call per group
serves all games.

The keys of each row are listed in :mod:`amtc.rollout.rows`.

With ``curriculum="none"`` the games are :class:`amtc.envs.goal_reaching.GoalReachingEnv` s played
``n_trials`` goals per episode (the no-curriculum baseline): every row is a student row.

The games, and how one turn of a game becomes a row, live in :mod:`amtc.rollout.shards`; with
``processes`` > 1 some of them are stepped in child processes, with the same rows.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Unbounded
from torchrl.envs import EnvBase

from amtc.envs.rules import CURRICULA, NO_CURRICULUM, TEACHERS
from amtc.rollout.rows import row_spec, slice_views, stack_rows, view_arrays, view_bytes
from amtc.rollout.shards import (
    NEXT_TRIAL,
    GameShard,
    GameShardProcess,
    game_world,
    no_curriculum_kwargs,
    shared_memory,
)


class TeacherStudentBatchEnv(EnvBase):
    """``num_games`` teacher-student games as one TorchRL env of batch size ``[num_games]``.

    With ``processes`` > 1 the games are split into that many contiguous shards; the first is
    stepped here and each other one in a child process (:mod:`amtc.rollout.shards`), so the physics
    of the shards runs on several cores at once. The rows are the same for any ``processes``.
    """

    def __init__(self, num_games: int, curriculum: str = TEACHERS, seed: int = 0,
                 device: str | torch.device = "cpu", processes: int = 1, **game_kwargs: Any):
        if num_games < 1:
            raise ValueError(f"num_games must be >= 1, got {num_games}")
        if curriculum not in CURRICULA:
            raise ValueError(f"curriculum must be one of {', '.join(CURRICULA)}, got {curriculum!r}")
        if isinstance(processes, bool) or not isinstance(processes, int) or not 1 <= processes <= num_games:
            raise ValueError(f"processes must be an int in [1, num_games = {num_games}], got {processes!r}")
        super().__init__(batch_size=torch.Size([num_games]), device=device)
        self.curriculum = curriculum
        sizes = [len(part) for part in np.array_split(np.arange(num_games), processes)]
        self._bounds = np.cumsum([0, *sizes]).tolist()
        self._shards: list[GameShard | GameShardProcess] = []
        self.world_spec = spec = game_world(game_kwargs)
        memory, memory_fd = shared_memory(view_bytes(num_games, spec)) if processes > 1 else (None, None)
        self._views = view_arrays(num_games, memory, spec)
        try:
            self._shards.append(GameShard(sizes[0], curriculum, game_kwargs,
                                          slice_views(self._views, 0, sizes[0])))
            for start, size in zip(self._bounds[1:], sizes[1:]):
                self._shards.append(GameShardProcess(size, curriculum, game_kwargs, num_games=num_games,
                                                     start=start, memory_fd=memory_fd))
        except BaseException:
            self._close_shards()
            raise
        finally:
            if memory_fd is not None:
                os.close(memory_fd)
        if curriculum == NO_CURRICULUM:
            self.n_teachers, self._n_trials = 1, no_curriculum_kwargs(game_kwargs)[0]
        else:
            self.n_teachers = self._shards[0].games[0].n_teachers
        self._seed = seed
        self._resets = 0
        self._restored = False
        self.observation_spec = row_spec(num_games, device, spec)
        self.action_spec = Bounded(
            torch.as_tensor(spec.action_low).expand(num_games, 2),
            torch.as_tensor(spec.action_high).expand(num_games, 2),
            shape=(num_games, 2), dtype=torch.float32, device=device,
        )
        self.reward_spec = Unbounded(shape=(num_games, 1), device=device)
        self._rows: list[dict[str, Any]] = [{} for _ in range(num_games)]

    @property
    def processes(self) -> int:
        return len(self._shards)

    def _call(self, method: str, per_shard: list[tuple] | None = None) -> list[Any]:
        """``method`` on every shard (``per_shard[i]``: shard i's arguments), results in order.

        The child processes are sent theirs first, so they run while this process runs the
        first shard. Every answer is collected before the first error is raised, so no stale
        answer is left in a pipe for the next call.
        """
        per_shard = per_shard or [()] * len(self._shards)
        sent, first_error = [], None
        for index in reversed(range(len(self._shards))):
            try:
                self._shards[index].send(method, *per_shard[index])
                sent.append(index)
            except Exception as error:  # noqa: BLE001 - raised below, once the others have answered
                first_error = first_error or error
        results: list[Any] = [None] * len(self._shards)
        for index in sorted(sent):
            try:
                results[index] = self._shards[index].receive()
            except Exception as error:  # noqa: BLE001 - raised below, once the others have answered
                first_error = first_error or error
        if first_error is not None:
            raise first_error
        return results

    def _split(self, values: list) -> list[tuple]:
        return [(values[start:stop],) for start, stop in zip(self._bounds, self._bounds[1:])]

    def _reset_request(self, index: int) -> int | str:
        """A new seed for game ``index``, or the next goal of a no-curriculum episode."""
        trial = self._rows[index].get("trial", 0)
        if self.curriculum == NO_CURRICULUM and 0 < trial < self._n_trials:
            return NEXT_TRIAL
        seed = self._seed + 1_000_003 * index + self._resets
        self._resets += 1
        return seed

    # TorchRL --------------------------------------------------------------------------------

    def _stack(self, done: list[bool] | None = None) -> TensorDict:
        return stack_rows(self._rows, self._views, self.device, done)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDict:
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict["_reset"].reshape(-1).tolist()
        if mask is None and self._restored:
            self._restored = False
            mask = [False] * len(self._rows)
        requests = [self._reset_request(index) if mask is None or mask[index] else None
                    for index in range(len(self._rows))]
        rows = [row for shard_rows in self._call("reset", self._split(requests)) for row in shard_rows]
        for index, row in enumerate(rows):
            if row is not None:
                self._rows[index] = row
        return self._stack()

    def _step(self, tensordict: TensorDictBase) -> TensorDict:
        actions = tensordict["action"].detach().cpu().numpy()
        rows, done = [], []
        for shard_rows, shard_done in self._call("step", self._split(actions)):
            rows += shard_rows
            done += shard_done
        self._rows = rows
        return self._stack(done)

    def state_dict(self) -> dict:
        """Every game mid-episode and the rows they last produced, for an exact resume."""
        games = [state for shard_states in self._call("state_dict") for state in shard_states]
        rows = []
        for index, row in enumerate(self._rows):
            saved = dict(row)
            for group, arrays in self._views.items():
                saved[group] = {key: array[index].copy() for key, array in arrays.items()} if row.get(group) else None
            rows.append(saved)
        return {"games": games, "rows": rows, "seed": self._seed, "resets": self._resets}

    def load_state_dict(self, state: dict) -> None:
        """Continue from :meth:`state_dict`: the next full reset hands back the saved rows
        instead of starting new episodes, so a new collector picks up where the old one was."""
        if len(state["games"]) != len(self._rows):
            raise ValueError(f"saved env has {len(state['games'])} games, this one {len(self._rows)}")
        self._call("load_state_dict", self._split(state["games"]))
        self._rows = []
        for index, saved in enumerate(state["rows"]):
            row = dict(saved)
            for group, arrays in self._views.items():
                view = saved.get(group)
                row[group] = view is not None
                if view is not None:
                    for key, array in arrays.items():
                        array[index] = view[key]
            self._rows.append(row)
        self._seed, self._resets = state["seed"], state["resets"]
        self._restored = True

    def _set_seed(self, seed: int | None) -> None:
        self._seed = 0 if seed is None else int(seed)
        self._resets = 0

    def _close_shards(self) -> None:
        for shard in self._shards:
            shard.close()
        self._shards = []

    def close(self, *, raise_if_closed: bool = True) -> None:
        self._close_shards()
        super().close(raise_if_closed=raise_if_closed)
