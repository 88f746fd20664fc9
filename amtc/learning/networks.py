"""Actor and critic networks: a CNN over the occupancy map beside an MLP over the state.

Both networks see one agent's observation: ``state`` float32 (S,) and ``occupancy`` uint8
(C, 75, 75) with 0/1 values (converted to float inside the forward, so replay stays uint8).
The map goes through a stack of ReLU convolutions and is flattened; the state vector goes
through one ReLU linear layer; the two are concatenated and an MLP head maps them to the output.

- Actor: the head ends in 2 numbers squashed by tanh and mapped affinely onto the action box,
  so throttle covers all of [0, 1] and steer all of [-0.6, 0.6] rad.
- Critic Q(s, a): the action is concatenated to the state before the state MLP; the head ends
  in one number. TorchRL's ``TD3Loss`` makes the twin critics (two parameter copies).

Two presets (``NetworkSpec``). Sizes for a 75 x 75 map, C channels, state size S:

``PAPER``, our reading of the size of the paper code's networks (a Nature-DQN-like encoder)::

    conv 8x8 stride 4, C -> 32   75 -> 17
    conv 4x4 stride 2, 32 -> 64  17 -> 7
    conv 3x3 stride 1, 64 -> 64   7 -> 5     map features 64 * 5 * 5 = 1600
    state MLP  S (+2 in the critic) -> 64
    head       1664 -> 256 -> 256 -> 2 (actor) or 1 (critic)

``LIGHT``, the CPU default, chosen by measurement (``benchmarks/speed/update_speed.py``, 1 thread of
the 2-core dev machine): a student TD3 update takes about 0.72 s with ``PAPER`` at batch 512 and
65-80 ms with ``LIGHT`` at batch 128, about 10x cheaper, while the encoder still covers the whole
75 x 75 map::

    conv 8x8 stride 4, C -> 16   75 -> 17
    conv 4x4 stride 2, 16 -> 32  17 -> 7     map features 32 * 7 * 7 = 1568
    state MLP  S (+2 in the critic) -> 64
    head       1632 -> 128 -> 128 -> 2 (actor) or 1 (critic)

Three options, off in both presets (the ``default`` run config turns ``car_frame`` and ``goal_bearing`` on):

- ``map_pool``: max-pool the map by this factor before the convolutions (a coarser map, cheaper
  convolutions; max keeps every occupied pixel).
- ``car_frame``: append features computed from the state to the state MLP's input: the velocity
  in the car's frame [forward, left], and for the student the goal in the car's frame
  [forward, left, distance] / 11 m (:func:`car_frame_features`). They are exact functions of the
  observation, so the task is unchanged; the network no longer has to learn the rotation by the
  yaw before it can steer towards a goal.
- ``goal_bearing``: append the goal's bearing from the car's heading, atan2(left, forward) / pi
  (:func:`goal_bearing_feature`), to the student's state input. Another exact function of the
  observation: one number that grows with how far the car must turn. In the default run it made
  the student learn sooner (docs/results.md); the goals behind the car, which the teachers do not
  set, gained less.

Initialisation is PyTorch's default, drawn from the global torch RNG: the caller seeds it
(``torch.manual_seed``) once before building, and the same seed gives the same networks.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import NamedTuple

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torch.nn import functional as F
from torchrl.data import Bounded
from torchrl.modules import ValueOperator

from amtc.envs.raster import CAR, Raster
from amtc.envs.worlds import WorldSpec, world_spec

MAP_SIZE = 75
ACTION_DIM = 2
MAP_VIEWS = ("full", "crop", "none")


@dataclass(frozen=True)
class NetworkSpec:
    """Layer sizes of the actor and the critic (both use the same encoder and head sizes)."""

    conv_channels: tuple[int, ...]
    kernels: tuple[int, ...]
    strides: tuple[int, ...]
    state_hidden: int
    head: tuple[int, ...]
    map_pool: int = 1
    """Max-pool the map by this factor before the convolutions (1: none); max keeps every occupied
    pixel, so obstacles, the car and the goal survive at the coarser resolution."""
    car_frame: bool = False
    """Also feed the state MLP the velocity and (for the student) the goal in the car's own frame."""
    goal_bearing: bool = False
    """Also feed the student's state MLP the goal's bearing from the car's heading (rad / pi)."""
    map_view: str = "full"
    """What of the map the convolutions see: ``full`` (the whole map, pooled by ``map_pool``),
    ``crop`` (a ``crop`` x ``crop`` window centred on the car's pixel, north-up) or ``none``
    (no map: the state alone)."""
    crop: int = 21
    """Side of the ``crop`` window in pixels (odd; 21 pixels is 6.7 m)."""
    egocentric: bool = False
    """The student's state MLP reads only what is the same wherever the car stands and however it
    heads: roll, pitch and the car-frame features (needs ``car_frame``); teachers are unchanged."""

    def __post_init__(self):
        for name in ("conv_channels", "kernels", "strides", "head"):
            values = getattr(self, name)
            if not isinstance(values, tuple) or not all(
                isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in values
            ):
                raise ValueError(f"NetworkSpec.{name} must be a tuple of positive ints, got {values!r}")
        if not self.conv_channels:
            raise ValueError("NetworkSpec.conv_channels must name at least one conv layer")
        if not len(self.conv_channels) == len(self.kernels) == len(self.strides):
            raise ValueError(
                "NetworkSpec.conv_channels, kernels and strides must have the same length, got "
                f"{len(self.conv_channels)}, {len(self.kernels)} and {len(self.strides)}"
            )
        for name in ("state_hidden", "map_pool"):
            value = getattr(self, name)
            if not (isinstance(value, int) and not isinstance(value, bool) and value > 0):
                raise ValueError(f"NetworkSpec.{name} must be a positive int, got {value!r}")
        for name in ("car_frame", "goal_bearing", "egocentric"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"NetworkSpec.{name} must be a bool, got {getattr(self, name)!r}")
        if self.egocentric and not self.car_frame:
            raise ValueError("NetworkSpec.egocentric needs car_frame: the car-frame features are what it keeps")
        if self.map_view not in MAP_VIEWS:
            raise ValueError(f"NetworkSpec.map_view must be one of {', '.join(MAP_VIEWS)}, got {self.map_view!r}")
        if isinstance(self.crop, bool) or not isinstance(self.crop, int) or self.crop < 1 or self.crop % 2 == 0:
            raise ValueError(f"NetworkSpec.crop must be an odd positive int, got {self.crop!r}")

    def map_output_size(self, map_size: int = MAP_SIZE) -> int:
        """Side of the last conv layer's output (0 without a map); ValueError if the stack does
        not fit what it sees."""
        if self.map_view == "none":
            return 0
        if self.map_view == "crop":
            size = self.crop
        elif map_size % self.map_pool:
            raise ValueError(f"NetworkSpec.map_pool ({self.map_pool}) must divide the map size ({map_size})")
        else:
            size = map_size // self.map_pool
        for kernel, stride in zip(self.kernels, self.strides):
            if size < kernel:
                raise ValueError(
                    f"conv kernels {self.kernels} with strides {self.strides} do not fit a "
                    f"{size} x {size} map"
                )
            size = (size - kernel) // stride + 1
        return size


PAPER = NetworkSpec(
    conv_channels=(32, 64, 64),
    kernels=(8, 4, 3),
    strides=(4, 2, 1),
    state_hidden=64,
    head=(256, 256),
)
LIGHT = NetworkSpec(
    conv_channels=(16, 32),
    kernels=(8, 4),
    strides=(4, 2),
    state_hidden=64,
    head=(128, 128),
)
PRESETS = {"paper": PAPER, "light": LIGHT}


def make_action_spec(device: torch.device | str | None = None, world: WorldSpec | None = None) -> Bounded:
    """The world's action box (the car's: [throttle in [0, 1], steer in [-0.6, 0.6]]) as a TorchRL spec."""
    world = world_spec() if world is None else world
    return Bounded(
        low=torch.as_tensor(world.action_low),
        high=torch.as_tensor(world.action_high),
        shape=(ACTION_DIM,),
        dtype=torch.float32,
        device=device,
    )


def _mlp(in_features: int, hidden: tuple[int, ...], out_features: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    for width in hidden:
        layers += [nn.Linear(in_features, width), nn.ReLU()]
        in_features = width
    layers.append(nn.Linear(in_features, out_features))
    return nn.Sequential(*layers)


def is_student_state(state_dim: int, world: WorldSpec | None = None) -> bool:
    """Whether a state of ``state_dim`` entries is the student's (the body's state, then the goal)."""
    return state_dim == (world_spec() if world is None else world).state_dim + 2


def car_frame_size(state_dim: int, world: WorldSpec | None = None) -> int:
    """Entries :func:`car_frame_features` adds: 2 (velocity), plus 3 (goal) for a student state."""
    return 2 + (3 if is_student_state(state_dim, world) else 0)


def car_frame_features(state: torch.Tensor, goal_bearing: bool = False, world: WorldSpec | None = None
                       ) -> torch.Tensor:
    """``state`` with the velocity in the body's frame [forward, left] (m/s) appended, and for a
    student state (the goal last) the goal [forward, left, distance] / the world's half extent
    (then, with ``goal_bearing``, :func:`goal_bearing_feature` from the same goal); for a world
    whose body has a heading (the car's yaw).

    The world-frame state makes a network learn the rotation by the yaw before it can steer;
    these features are exact functions of the same state, so they add no information.
    """
    world = world_spec() if world is None else world
    if world.heading is None:
        raise ValueError(f"the {world.name} world's body has no heading: it has no frame of its own")
    vx, vy = world.velocity
    extra = list(_in_car_frame(state, state[..., vx], state[..., vy], world))
    if is_student_state(state.shape[-1], world):
        dx, dy = _goal_offset(state, world)
        forward, left = _in_car_frame(state, dx, dy, world)
        scale = world.half_extent[0]
        extra += [forward / scale, left / scale, torch.hypot(dx, dy) / scale]
        if goal_bearing:
            extra.append(_bearing(forward, left))
    return torch.cat([state, torch.stack(extra, dim=-1)], dim=-1)


def _in_car_frame(state: torch.Tensor, x: torch.Tensor, y: torch.Tensor, world: WorldSpec
                  ) -> tuple[torch.Tensor, torch.Tensor]:
    """A world-frame vector (x, y) as [forward, left] in the frame of the body of ``state``."""
    yaw = state[..., world.heading] * math.pi
    cos, sin = torch.cos(yaw), torch.sin(yaw)
    return cos * x + sin * y, cos * y - sin * x


def _goal_offset(state: torch.Tensor, world: WorldSpec) -> tuple[torch.Tensor, torch.Tensor]:
    """The goal of a student state (goal last) seen from the body, in the world frame (m)."""
    goal = world.state_dim
    return state[..., goal] - state[..., 0], state[..., goal + 1] - state[..., 1]


def goal_bearing_feature(state: torch.Tensor, world: WorldSpec | None = None) -> torch.Tensor:
    """(..., 1): the goal's bearing seen from the body, atan2(left, forward) / pi in [-1, 1], for a
    student state (the goal last), in a world whose body has a heading.

    An exact function of the state, like the car-frame goal, but one number that grows with how
    far the car must turn, where the car-frame goal turns a goal behind the car into a sign change
    of ``forward``. Teachers in short drives set almost no goals behind the car, so a feature that
    extends smoothly past the goals they do set is the one the student can extrapolate along.
    """
    world = world_spec() if world is None else world
    return _bearing(*_in_car_frame(state, *_goal_offset(state, world), world)).unsqueeze(-1)


def _bearing(forward: torch.Tensor, left: torch.Tensor) -> torch.Tensor:
    """atan2(left, forward) / pi: the bearing of a car-frame vector, in [-1, 1]."""
    return torch.atan2(left, forward) / math.pi


def max_pool_map(maps: torch.Tensor, factor: int) -> torch.Tensor:
    """(B, C, H, W) -> (B, C, H / factor, W / factor), the max of each factor x factor block.

    A reshape and ``amax``, which works on the uint8 maps themselves: converting to float after
    pooling touches ``factor ** 2`` times fewer values (``nn.MaxPool2d`` needs floats and cost
    more than the convolutions).
    """
    batch, channels, height, width = maps.shape
    blocks = maps.reshape(batch, channels, height // factor, factor, width // factor, factor)
    return blocks.amax(dim=(3, 5))


def car_window(maps: torch.Tensor, state: torch.Tensor, side: int, raster: Raster = CAR) -> torch.Tensor:
    """(B, C, H, W) maps -> (B, C, side, side): the window centred on each body's pixel, north-up.

    The body's pixel comes from its (x, y) in ``state`` with the geometry of the ``raster`` the
    maps were drawn on (:meth:`amtc.envs.raster.Raster.pixel_of`; the car's by default). Outside
    the map the obstacle channel (1) reads as occupied, like the walls it continues, and every
    other channel as empty.
    """
    batch, channels, height, width = maps.shape
    x, y = state[:, 0].double(), state[:, 1].double()
    column = torch.floor((x + raster.half) / raster.pixel_size).long().clamp(0, width - 1)
    row = torch.floor((raster.half - y) / raster.pixel_size).long().clamp(0, height - 1)
    offsets = torch.arange(side, device=maps.device) - side // 2
    rows, columns = row[:, None] + offsets, column[:, None] + offsets
    inside = ((rows >= 0) & (rows < height))[:, :, None] & ((columns >= 0) & (columns < width))[:, None, :]
    flat_index = rows.clamp(0, height - 1)[:, :, None] * width + columns.clamp(0, width - 1)[:, None, :]
    window = torch.gather(maps.reshape(batch, channels, height * width), 2,
                          flat_index.reshape(batch, 1, side * side).expand(batch, channels, side * side))
    window = window.reshape(batch, channels, side, side) * inside[:, None].to(maps.dtype)
    if channels > 1:
        window[:, 1] |= (~inside).to(maps.dtype)
    return window


class EncoderInputs(NamedTuple):
    """What an encoder's layers read, computed from (state, map) once: the state MLP's input
    (the car-frame features, pose-free selection and goal bearing applied) and the float maps the
    convolutions see (pooled or cropped), None without a map."""

    vector: torch.Tensor
    maps: torch.Tensor | None


Params = Mapping[str, torch.Tensor]
"""A network's parameters by name (``named_parameters`` names), used in place of its own."""


def run_layers(layers: nn.Sequential, x: torch.Tensor, params: Params | None, prefix: str) -> torch.Tensor:
    """``layers(x)``, or with ``params`` the same layers on those tensors (named ``prefix`` +
    the layer's own names): the functional form calls the same kernels in the same order, so
    both give the same numbers to the bit."""
    if params is None:
        return layers(x)
    for name, layer in layers.named_children():
        if isinstance(layer, nn.Linear):
            x = F.linear(x, params[f"{prefix}{name}.weight"], params[f"{prefix}{name}.bias"])
        elif isinstance(layer, nn.Conv2d):
            x = F.conv2d(x, params[f"{prefix}{name}.weight"], params[f"{prefix}{name}.bias"], layer.stride,
                         layer.padding, layer.dilation, layer.groups)
        elif next(layer.parameters(recurse=True), None) is None:
            x = layer(x)
        else:
            raise TypeError(f"run_layers has no functional form for {type(layer).__name__}")
    return x


class MapStateEncoder(nn.Module):
    """Features of (state, map): conv stack over the map, one linear layer over the state (with
    the car-frame features when ``network.car_frame``) and any ``extra`` inputs after it.

    Accepts any leading batch dimensions (none for a single observation). ``prepare`` computes
    the inputs of the layers and ``encode`` runs them, so a learner that runs several networks
    of the same spec on one batch computes the inputs once (:mod:`amtc.learning.td3_losses`).
    """

    def __init__(self, *, state_dim: int, map_channels: int, network: NetworkSpec, extra_dim: int = 0,
                 map_size: int = MAP_SIZE, world: WorldSpec | None = None):
        super().__init__()
        if state_dim <= 0 or map_channels <= 0 or extra_dim < 0:
            raise ValueError(
                f"state_dim and map_channels must be positive and extra_dim >= 0, got {state_dim}, "
                f"{map_channels} and {extra_dim}"
            )
        self.world = world = world_spec() if world is None else world
        if (network.car_frame or network.goal_bearing) and world.heading is None:
            raise ValueError(f"network.car_frame and network.goal_bearing need a body with a heading; the "
                             f"{world.name} world's has none")
        layers: list[nn.Module] = []
        in_channels = map_channels
        for channels, kernel, stride in zip(network.conv_channels, network.kernels, network.strides):
            layers += [nn.Conv2d(in_channels, channels, kernel, stride), nn.ReLU()]
            in_channels = channels
        self.map_view = network.map_view
        self.crop = network.crop
        self.raster = world.raster()
        self.conv = nn.Sequential(*layers, nn.Flatten()) if self.map_view != "none" else None
        self.car_frame = network.car_frame
        student = is_student_state(state_dim, world)
        self.goal_bearing = network.goal_bearing and student
        self.egocentric = network.egocentric and student
        kept_state = len(world.pose_free) if self.egocentric else state_dim
        vector_dim = (kept_state + (car_frame_size(state_dim, world) if self.car_frame else 0)
                      + int(self.goal_bearing) + extra_dim)
        self.vector = nn.Sequential(nn.Linear(vector_dim, network.state_hidden), nn.ReLU())
        self.map_channels = map_channels
        self.map_size = map_size
        self.map_pool = network.map_pool
        self.out_features = in_channels * network.map_output_size(map_size) ** 2 + network.state_hidden

    def input_spec(self) -> tuple:
        """What ``prepare`` depends on: encoders with equal specs take the same inputs."""
        return (self.map_view, self.crop, self.map_pool, self.car_frame, self.goal_bearing, self.egocentric)

    def prepare(self, state: torch.Tensor, occupancy: torch.Tensor) -> EncoderInputs:
        """The inputs of the layers: exact functions of the observation."""
        if self.car_frame:
            vector = car_frame_features(state, goal_bearing=self.goal_bearing, world=self.world)
            if self.egocentric:
                vector = vector[..., self.world.pose_free + tuple(range(state.shape[-1], vector.shape[-1]))]
        elif self.goal_bearing:
            vector = torch.cat([state, goal_bearing_feature(state, self.world)], dim=-1)
        else:
            vector = state
        if self.conv is None:
            return EncoderInputs(vector, None)
        maps = occupancy.reshape(-1, *occupancy.shape[-3:])
        if self.map_view == "crop":
            maps = car_window(maps, state.reshape(-1, state.shape[-1]), self.crop, self.raster)
        elif self.map_pool > 1:
            maps = max_pool_map(maps, self.map_pool)
        return EncoderInputs(vector, maps.to(torch.float32))

    def encode(self, inputs: EncoderInputs, extra: torch.Tensor | None = None, params: Params | None = None,
               prefix: str = "") -> torch.Tensor:
        """The features, from ``prepare``'s inputs (and ``params`` in place of this module's own,
        named ``prefix`` + this module's names)."""
        vector = inputs.vector if extra is None else torch.cat([inputs.vector, extra], dim=-1)
        vector = run_layers(self.vector, vector, params, f"{prefix}vector.")
        if self.conv is None:
            return vector
        batch_shape = vector.shape[:-1]
        map_features = run_layers(self.conv, inputs.maps, params, f"{prefix}conv.").reshape(*batch_shape, -1)
        return torch.cat([map_features, vector], dim=-1)

    def forward(self, state: torch.Tensor, occupancy: torch.Tensor,
                extra: torch.Tensor | None = None) -> torch.Tensor:
        return self.encode(self.prepare(state, occupancy), extra)


class ConvActor(nn.Module):
    """Deterministic policy pi(state, occupancy) -> action inside the box [low, high]."""

    def __init__(
        self,
        *,
        state_dim: int,
        map_channels: int,
        network: NetworkSpec,
        action_low: torch.Tensor,
        action_high: torch.Tensor,
        map_size: int = MAP_SIZE,
        world: WorldSpec | None = None,
    ):
        super().__init__()
        action_low = torch.as_tensor(action_low, dtype=torch.float32)
        action_high = torch.as_tensor(action_high, dtype=torch.float32)
        if action_low.shape != action_high.shape or action_low.ndim != 1 or not (action_low < action_high).all():
            raise ValueError(f"action bounds must be 1-d with low < high, got {action_low} and {action_high}")
        self.encoder = MapStateEncoder(
            state_dim=state_dim, map_channels=map_channels, network=network, map_size=map_size, world=world
        )
        self.head = _mlp(self.encoder.out_features, network.head, action_low.numel())
        self.register_buffer("action_low", action_low)
        self.register_buffer("action_high", action_high)

    def act(self, inputs: EncoderInputs, params: Params | None = None) -> torch.Tensor:
        """The action from the encoder's prepared inputs (with ``params`` in place of this actor's own)."""
        features = self.encoder.encode(inputs, params=params, prefix="encoder.")
        squashed = torch.tanh(run_layers(self.head, features, params, "head."))
        return self.action_low + (squashed + 1.0) * 0.5 * (self.action_high - self.action_low)

    def forward(self, state: torch.Tensor, occupancy: torch.Tensor) -> torch.Tensor:
        return self.act(self.encoder.prepare(state, occupancy))


class ConvCritic(nn.Module):
    """Q(state, occupancy, action) -> one value, shape (..., 1)."""

    def __init__(
        self,
        *,
        state_dim: int,
        map_channels: int,
        network: NetworkSpec,
        action_dim: int = ACTION_DIM,
        map_size: int = MAP_SIZE,
        world: WorldSpec | None = None,
    ):
        super().__init__()
        self.encoder = MapStateEncoder(
            state_dim=state_dim, map_channels=map_channels, network=network, extra_dim=action_dim,
            map_size=map_size, world=world,
        )
        self.head = _mlp(self.encoder.out_features, network.head, 1)

    def value(self, inputs: EncoderInputs, action: torch.Tensor, params: Params | None = None) -> torch.Tensor:
        """Q from the encoder's prepared inputs (with ``params`` in place of this critic's own)."""
        return run_layers(self.head, self.encoder.encode(inputs, action, params=params, prefix="encoder."),
                          params, "head.")

    def forward(self, state: torch.Tensor, occupancy: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.value(self.encoder.prepare(state, occupancy), action)


def make_actor(
    *,
    state_dim: int,
    map_channels: int,
    network: NetworkSpec = LIGHT,
    action_spec: Bounded | None = None,
    device: torch.device | str | None = None,
    world: WorldSpec | None = None,
) -> TensorDictModule:
    """The actor as a TensorDictModule: ["state", "occupancy"] -> ["action"], in ``world`` (None:
    the default world, the car), whose action box it acts in unless ``action_spec`` says otherwise."""
    if action_spec is None:
        action_spec = make_action_spec(world=world)
    module = ConvActor(
        state_dim=state_dim,
        map_channels=map_channels,
        network=network,
        action_low=action_spec.space.low.cpu(),
        action_high=action_spec.space.high.cpu(),
        world=world,
    )
    return TensorDictModule(module, in_keys=["state", "occupancy"], out_keys=["action"]).to(device)


def make_critic(
    *,
    state_dim: int,
    map_channels: int,
    network: NetworkSpec = LIGHT,
    action_dim: int = ACTION_DIM,
    device: torch.device | str | None = None,
    world: WorldSpec | None = None,
) -> ValueOperator:
    """The critic as a ValueOperator: ["state", "occupancy", "action"] -> ["state_action_value"]."""
    module = ConvCritic(state_dim=state_dim, map_channels=map_channels, network=network, action_dim=action_dim,
                        world=world)
    return ValueOperator(
        module, in_keys=["state", "occupancy", "action"], out_keys=["state_action_value"]
    ).to(device)
