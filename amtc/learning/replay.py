"""Replay buffers of per-agent transitions, and their compact form in checkpoints.

Buffers are TorchRL ``TensorDictReplayBuffer`` s on ``LazyTensorStorage``. Buffers of networks
that read maps keep them 8 pixels to a byte (:class:`PackedMaps`), and give them back whole, as
uint8 0/1 maps, when sampled.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, RandomSampler, TensorDictReplayBuffer
from torchrl.envs.transforms import Transform

from amtc.envs.raster import MAP_PIXELS

MAP_KEYS = ("occupancy", ("next", "occupancy"))
"""Where transitions hold their maps (trace rows have no ``next``)."""

_BIT_SHIFTS = torch.arange(7, -1, -1, dtype=torch.uint8)
"""Bit ``i`` of a packed byte is pixel ``8 * byte + i``, most significant first (``np.packbits``)."""


def packed_size(height: int, width: int) -> int:
    """Bytes a packed ``height`` x ``width`` map channel takes (the last byte padded with zeros)."""
    return -(-height * width // 8)


def pack_maps(maps: torch.Tensor) -> torch.Tensor:
    """uint8 0/1 maps [..., H, W] as uint8 [..., ceil(H * W / 8)], 8 pixels a byte."""
    if maps.dtype != torch.uint8 or maps.ndim < 2:
        raise ValueError(f"maps must be uint8 [..., H, W], got {maps.dtype} {tuple(maps.shape)}")
    if maps.numel() and int(maps.max()) > 1:
        raise ValueError(f"maps must hold only 0 and 1 to be packed, found {int(maps.max())}")
    pixels = maps.shape[-2] * maps.shape[-1]
    n_bytes = packed_size(maps.shape[-2], maps.shape[-1])
    flat = torch.nn.functional.pad(maps.reshape(*maps.shape[:-2], pixels), (0, 8 * n_bytes - pixels))
    return (flat.reshape(*flat.shape[:-1], n_bytes, 8) << _BIT_SHIFTS).sum(-1, dtype=torch.uint8)


def unpack_maps(packed: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """The uint8 0/1 maps [..., height, width] that :func:`pack_maps` was given."""
    if packed.dtype != torch.uint8 or packed.shape[-1:] != (packed_size(height, width),):
        raise ValueError(f"expected uint8 [..., {packed_size(height, width)}] packed maps of {height} x {width}, "
                         f"got {packed.dtype} {tuple(packed.shape)}")
    bits = (packed.unsqueeze(-1) >> _BIT_SHIFTS) & 1
    return bits.reshape(*packed.shape[:-1], -1)[..., : height * width].reshape(*packed.shape[:-1], height, width)


class PackedMaps(Transform):
    """A replay buffer transform: maps packed 8 pixels to a byte when stored, whole when sampled.

    A student transition of a map-reading run (two 3 x 75 x 75 maps) then takes 4.3 KB instead of
    34 KB, so the cpu-random run's buffers take about 2 GB instead of 15. Unpacking costs about
    5 ms a batch of 256 on one core, next to 6 ms for gathering the whole maps it no longer copies.
    Sampling draws the same indices as a buffer without it, so runs are unchanged.
    """

    def __init__(self, pixels: int = MAP_PIXELS):
        keys = list(MAP_KEYS)
        super().__init__(in_keys=keys, out_keys=keys, in_keys_inv=keys, out_keys_inv=keys)
        self.set_missing_tolerance(True)
        self.pixels = pixels

    def _apply_transform(self, packed: torch.Tensor) -> torch.Tensor:
        return unpack_maps(packed, self.pixels, self.pixels)

    def _inv_apply_transform(self, maps: torch.Tensor) -> torch.Tensor:
        return pack_maps(maps)


def packs_maps(buffer: TensorDictReplayBuffer) -> bool:
    """Whether ``buffer`` keeps its maps packed (see :class:`PackedMaps`)."""
    return any(isinstance(transform, PackedMaps) for transform in buffer.transform)


def without_maps(rows: TensorDict) -> TensorDict:
    """``rows`` with every map (each ``occupancy`` entry, at any depth) replaced by zeros of shape
    (C, 1, 1), in a new TensorDict (``rows`` is left as it is): for networks that read no map
    (``map_view: none``), a student transition then takes about 100 bytes in replay instead of
    34 KB, and collected rows carry no maps through the trials."""
    keys = [key for key in rows.keys(include_nested=True, leaves_only=True)
            if (key if isinstance(key, str) else key[-1]) == "occupancy"]
    stripped = rows.exclude(*keys)
    for key in keys:
        maps = rows.get(key)
        stripped.set(key, maps.new_zeros((*maps.shape[:-2], 1, 1)))
    return stripped


def make_buffer(size: int, batch_size: int, packed_maps: bool = False) -> TensorDictReplayBuffer:
    """A uniform replay buffer of ``size`` transitions, sampled ``batch_size`` at a time; with
    ``packed_maps``, its maps are stored 8 pixels to a byte (:class:`PackedMaps`)."""
    return TensorDictReplayBuffer(storage=LazyTensorStorage(max_size=size), batch_size=batch_size,
                                  transform=PackedMaps() if packed_maps else None)


class BatchSampler:
    """``buffer.sample()`` without its per-call machinery: the same indices from the same draw of
    the torch RNG, the same rows (maps unpacked as :class:`PackedMaps` gives them), gathered
    straight from the storage's tensors.

    A TorchRL buffer's ``sample`` runs its sampler, writer locks, storage indexing, collate
    function and transforms through TensorDict code on every call: about 0.5 ms on this CPU,
    a tenth of a small learner's whole gradient step. Only a uniform sampler over a 1-d tensor
    storage with at most :class:`PackedMaps` for a transform is supported, and checked.
    """

    def __init__(self, buffer: TensorDictReplayBuffer):
        transforms = list(buffer.transform)
        if not isinstance(buffer.sampler, RandomSampler) or not isinstance(buffer.storage, LazyTensorStorage) \
                or any(not isinstance(transform, PackedMaps) for transform in transforms):
            raise ValueError("BatchSampler needs a uniform sampler over a LazyTensorStorage, with at most "
                             "PackedMaps as its transform")
        self.buffer = buffer
        self._pixels = transforms[0].pixels if transforms else None
        self._storage: TensorDict | None = None
        self._leaves: list[tuple] = []

    def __len__(self) -> int:
        return len(self.buffer)

    @property
    def batch_size(self) -> int:
        return self.buffer.batch_size

    def sample(self) -> TensorDict:
        storage = self.buffer.storage
        if storage._storage is not self._storage:
            # The storage's tensors are allocated on its first write and replaced only by a load.
            self._storage = storage._storage
            self._leaves = list(self._storage.items(include_nested=True, leaves_only=True))
        index = storage._rand_given_ndim(self.buffer.batch_size)
        rows = {key: tensor[index] for key, tensor in self._leaves}
        if self._pixels is not None:
            for key in MAP_KEYS:
                if key in rows:
                    rows[key] = unpack_maps(rows[key], self._pixels, self._pixels)
        return TensorDict(rows, batch_size=[index.shape[0]])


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
    """A 0/1 uint8 tensor (the maps) as ``{packed_bits, shape}``, 8x smaller; others as a copy of
    their own (``torch.save`` of a slice writes the whole storage it views: all ``max_size`` rows)."""
    if tensor.dtype != torch.uint8 or tensor.numel() == 0 or bool((tensor > 1).any()):
        return tensor.clone()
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
    """The buffer's ``state_dict`` with only its filled rows (copied out of the full-size storage,
    so that saving it writes only them), its 0/1 maps packed 8 to a byte.

    A checkpoint of a run whose buffers kept maps one byte a pixel was about 0.22 GB instead of
    1.5 GB; maps that :class:`PackedMaps` stores are packed already and are saved as they are.
    """
    state = buffer.state_dict()
    storage = state["_storage"]
    if storage.get("initialized"):
        filled = storage["_len"]
        _map_tensors(storage["_storage"], lambda t: _pack_binary(t[:filled]))
    return state


def load_buffer_state_dict(buffer: TensorDictReplayBuffer, state: dict) -> None:
    """Restore :func:`buffer_state_dict`, padding the rows back to the storage's full size.

    Whole maps saved from a buffer that kept them one byte a pixel are packed on the way in when
    ``buffer`` packs its maps, so such checkpoints resume too.
    """
    storage = state["_storage"]
    if storage.get("initialized"):
        size = buffer.storage.max_size
        packing = packs_maps(buffer)

        def pad(value) -> torch.Tensor:
            tensor = _unpack_binary(value)
            maps = tensor.dtype == torch.uint8 and tensor.ndim == 4
            if packing and maps and tensor.shape[-2:] == (MAP_PIXELS, MAP_PIXELS):
                tensor = pack_maps(tensor)
            full = torch.zeros((size, *tensor.shape[1:]), dtype=tensor.dtype)
            full[: tensor.shape[0]] = tensor
            return full

        _map_tensors(storage["_storage"], pad)
    buffer.load_state_dict(state)
