"""Replay buffers of per-agent transitions, and their compact form in checkpoints.

Buffers are TorchRL ``TensorDictReplayBuffer`` s on ``LazyTensorStorage`` (maps stay uint8).
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer


def without_maps(transitions: TensorDict) -> TensorDict:
    """``transitions`` with every map (``occupancy``, and ``next.occupancy`` where present)
    replaced by zeros of shape (C, 1, 1): for networks that read no map (``map_view: none``), a
    student transition then takes about 100 bytes in replay instead of 34 KB."""
    stripped = transitions.clone(recurse=False)
    for key in ("occupancy", ("next", "occupancy")):
        if key in transitions.keys(include_nested=True):
            maps = transitions.get(key)
            stripped.set(key, torch.zeros(*maps.shape[:-2], 1, 1, dtype=maps.dtype))
    return stripped


def make_buffer(size: int, batch_size: int) -> TensorDictReplayBuffer:
    """A uniform replay buffer of ``size`` transitions, sampled ``batch_size`` at a time."""
    return TensorDictReplayBuffer(storage=LazyTensorStorage(max_size=size), batch_size=batch_size)


_PACKED = "packed_bits"
"""Key of the dict that stands in a checkpoint for a 0/1 uint8 tensor packed 8 values a byte."""


def _is_packed(value) -> bool:
    return isinstance(value, dict) and _PACKED in value


def _map_tensors(tree: dict, function) -> None:
    """Replace every tensor (or packed tensor) of a nested state dict in place; the dicts keep
    their metadata."""
    for key, value in tree.items():
        if isinstance(value, torch.Tensor) or _is_packed(value):
            tree[key] = function(value)
        elif isinstance(value, dict):
            _map_tensors(value, function)


def _pack_binary(tensor: torch.Tensor):
    """A 0/1 uint8 tensor (the maps) as ``{packed_bits, shape}``, 8x smaller; others as they are."""
    if tensor.dtype != torch.uint8 or tensor.numel() == 0 or bool((tensor > 1).any()):
        return tensor
    packed = np.packbits(tensor.contiguous().numpy().reshape(-1))
    return {_PACKED: torch.from_numpy(packed), "shape": tuple(tensor.shape)}


def _unpack_binary(value) -> torch.Tensor:
    """The tensor :func:`_pack_binary` was given."""
    if not _is_packed(value):
        return value
    shape = value["shape"]
    bits = np.unpackbits(value[_PACKED].numpy(), count=int(np.prod(shape)))
    return torch.from_numpy(bits.reshape(shape))


def buffer_state_dict(buffer: TensorDictReplayBuffer) -> dict:
    """The buffer's ``state_dict`` with only its filled rows, its 0/1 maps packed 8 to a byte.

    A checkpoint of the previous default run (buffers with maps) was about 0.22 GB instead of
    1.5 GB; the storage in memory is unchanged (allocated at its full size, maps one byte a pixel).
    """
    state = buffer.state_dict()
    storage = state["_storage"]
    if storage.get("initialized"):
        filled = storage["_len"]
        _map_tensors(storage["_storage"], lambda t: _pack_binary(t[:filled]))
    return state


def load_buffer_state_dict(buffer: TensorDictReplayBuffer, state: dict) -> None:
    """Restore :func:`buffer_state_dict`, padding the rows back to the storage's full size."""
    storage = state["_storage"]
    if storage.get("initialized"):
        size = buffer.storage.max_size

        def pad(value) -> torch.Tensor:
            tensor = _unpack_binary(value)
            full = torch.zeros((size, *tensor.shape[1:]), dtype=tensor.dtype)
            full[: tensor.shape[0]] = tensor
            return full

        _map_tensors(storage["_storage"], pad)
    buffer.load_state_dict(state)
