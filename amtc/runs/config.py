"""Reading and writing run configs: YAML presets, ``key=value`` overrides and run folders' copies,
into the typed sections of :mod:`amtc.runs.sections`.

Layers, later wins:

1. the sections' dataclass defaults: the paper's hyper-parameters (1 teacher x 4 goals, TD3 batch 512,
   replay 5000, 250/375 steps, ~10k episodes), except ``network.preset`` which defaults to the
   CPU-friendly ``light`` encoder;
2. one preset YAML file holding only the keys it sets (``load_config(None)`` uses
   ``configs/default.yaml``, the short laptop run that ``python -m amtc.train`` runs);
3. command-line overrides ``dotted.key=value``, the value parsed as YAML.

Presets live in ``configs/`` at the repository root and are found by name
(``load_config("smoke")``) relative to this file, which works from a checkout or an editable
install (``pip install -e .``). A path to any YAML file works too.

YAML is read with YAML 1.2 scalars: ``1e-3`` is a float (PyYAML's 1.1 rules read it as a string)
and only ``true``/``false`` are booleans (``yes``/``on`` stay strings).

Build configs with ``load_config``, ``config_from_dict`` or ``dataclasses.replace``; all validate.

A key given twice in one YAML mapping is an error, and so is an empty preset file (``{}`` is a
preset that sets nothing). Each field's docstring is its one-line description in ``--help``.

Why not OmegaConf's structured configs: tried with omegaconf 2.4.0 on this schema, they accept
what this checker exists to refuse. ``layout=yes`` became the string ``'True'`` (YAML 1.1
booleans reach a string key), ``batch_size='128'`` was converted to 128, and a bad list element
(``head=[3,x]``) failed with ``Value '$VALUE' ... could not be converted to Integer`` and no key
path. So the checker stays: strict types, YAML 1.2 scalars, errors naming the dotted key.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from amtc.envs.worlds import SCRIPT, import_world_module, world_source
from amtc.runs.files import atomic_write_bytes
from amtc.runs.sections import (
    SECTIONS,
    Config,
    ConfigError,
    check_version,
    coerce,
    field_names,
    section_class,
    type_name,
)

if TYPE_CHECKING:
    import torch


def _presets_folder() -> Path:
    """Where the presets are: the installed ``amtc.configs`` (a wheel holds ``amtc/configs/``, an
    editable install maps it onto the checkout's ``configs/``), or, for the package imported from
    a checkout without that mapping (``pytest`` in a checkout beside a ``pip install .``, as tox
    and distribution packagers run it), the checkout's own ``configs/`` beside ``amtc/``."""
    spec = importlib.util.find_spec("amtc.configs")
    if spec is not None and spec.submodule_search_locations:
        return Path(next(iter(spec.submodule_search_locations)))
    checkout = Path(__file__).resolve().parents[2] / "configs"
    if (checkout / f"{DEFAULT_PRESET}.yaml").is_file():
        return checkout
    raise ImportError("amtc.configs, the presets, is missing: reinstall amtc (pip install .)")


DEFAULT_PRESET = "default"

CONFIG_DIR = _presets_folder()
"""Folder of the named presets: ``configs/`` at the repository root, installed as ``amtc.configs``."""


def _unknown_key(key: str, valid: Sequence[str]) -> ConfigError:
    return ConfigError(f"unknown config key {key!r}; valid keys here: {', '.join(valid)}")


def config_from_dict(data: Mapping[str, Any]) -> Config:
    """Build and validate a ``Config`` from nested plain data; missing keys take the defaults."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"a config must be a mapping of keys, got {type_name(data)}")
    if "version" in data:
        check_version(data["version"])
    top = field_names(Config)
    for key in data:
        if key not in top:
            raise _unknown_key(str(key), top)
    import_worlds(data.get("imports") or ())
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key in SECTIONS:
            kwargs[key] = _section_from_dict(key, value)
        else:
            kwargs[key] = value
    return Config(**kwargs)


def import_worlds(imports: Any) -> None:
    """Import the config's ``imports`` (:func:`amtc.envs.worlds.import_world_module`), before its
    ``game.world`` is checked; a ``ConfigError`` names the one that fails."""
    for target in coerce(imports, tuple[str, ...], "imports"):
        try:
            import_world_module(target)
        except ImportError as error:
            raise ConfigError(f"imports: {error}") from error


def with_world_import(config: Config) -> Config:
    """``config`` with the module of its world in ``imports`` when the world was registered by a
    module that another process can import but the config does not name (the Python route:
    ``register_world`` in a module, then ``train``), so that ``amtc.evaluate`` and the worker
    processes see it from the run's ``config.yaml``."""
    source = world_source(config.game.world)
    if source is None or source == SCRIPT or source in config.imports:
        return config
    return dataclasses.replace(config, imports=(*config.imports, source))


def _section_from_dict(name: str, value: Any) -> Any:
    cls = section_class(name)
    if value is None:
        return cls()
    if not isinstance(value, Mapping):
        raise ConfigError(f"{name} is a section and must be a mapping of keys, got {value!r}")
    valid = field_names(cls)
    for key in value:
        if key not in valid:
            raise _unknown_key(f"{name}.{key}", valid)
    return cls(**value)


def config_to_dict(config: Config) -> dict[str, Any]:
    """Nested plain data (lists, not tuples) that ``config_from_dict`` reads back equal."""
    return _plain(dataclasses.asdict(config))


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


class _Loader(yaml.SafeLoader):
    """SafeLoader with YAML 1.2 booleans (true/false only) and floats (``1e-3`` is a float), that
    refuses a key given twice in one mapping (PyYAML keeps the last one silently)."""

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    "while constructing a mapping", node.start_mark,
                    f"found duplicate key {key!r}", key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


_BOOL_TAG = "tag:yaml.org,2002:bool"
_FLOAT_TAG = "tag:yaml.org,2002:float"
_Loader.yaml_implicit_resolvers = {
    first: [(tag, regex) for tag, regex in resolvers if tag not in (_BOOL_TAG, _FLOAT_TAG)]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_Loader.add_implicit_resolver(_BOOL_TAG, re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$"), list("tTfF"))
_Loader.add_implicit_resolver(
    _FLOAT_TAG,
    re.compile(
        r"""^(?:[-+]?[0-9][0-9_]*\.[0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?\.[0-9][0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+
        |[-+]?\.(?:inf|Inf|INF)
        |\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
    list("-+0123456789."),
)


def parse_yaml(text: str, source: str) -> Any:
    """Parse YAML text with the config's scalar rules; errors name ``source`` and the line."""
    try:
        return yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None) or getattr(err, "context_mark", None)
        where = f"{source}, line {mark.line + 1}" if mark is not None else source
        problem = getattr(err, "problem", None) or str(err)
        raise ConfigError(f"{where}: not valid YAML: {problem}") from err


def preset_names() -> list[str]:
    """Names of the presets in ``configs/``."""
    return sorted(p.stem for p in CONFIG_DIR.glob("*.yaml"))


def _resolve_path(path: str | Path) -> Path:
    candidate = Path(path)
    if candidate.is_file():
        return candidate
    is_name = isinstance(path, str) and "/" not in path and candidate.suffix not in (".yaml", ".yml")
    if is_name and (CONFIG_DIR / f"{path}.yaml").is_file():
        return CONFIG_DIR / f"{path}.yaml"
    hint = f"; presets by name: {', '.join(preset_names())}" if is_name else ""
    raise FileNotFoundError(f"config file not found: {candidate}{hint}")


def _read_yaml_file(path: Path) -> dict[str, Any]:
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as error:
        raise ConfigError(f"{path}: not a YAML text file ({error.reason} at byte {error.start})") from error
    data = parse_yaml(text, str(path))
    if data is None:
        raise ConfigError(f"{path}: the file is empty; a preset holds the keys it sets (write {{}} for none)")
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: a config file must hold a mapping of keys, got {type_name(data)}")
    return data


def _check_override_key(parts: Sequence[str], override: str) -> None:
    """Check an override's key path against the schema before its value is parsed."""
    top = field_names(Config)
    if parts[0] not in top:
        raise _unknown_key(parts[0], top)
    if parts[0] not in SECTIONS:
        if len(parts) > 1:
            raise ConfigError(f"override {override!r}: {parts[0]} is not a section and has no keys")
        return
    if len(parts) == 1:
        raise ConfigError(
            f"override {override!r}: {parts[0]} is a section; set one of its keys, e.g. {parts[0]}.<key>=value"
        )
    valid = field_names(section_class(parts[0]))
    if len(parts) > 2 or parts[1] not in valid:
        raise _unknown_key(".".join(parts), valid)


def apply_overrides(data: Mapping[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """Return a copy of nested config data with ``dotted.key=value`` overrides applied."""
    result = {k: dict(v) if isinstance(v, Mapping) else v for k, v in data.items()}
    for override in overrides:
        key, sep, text = override.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"override {override!r} must look like dotted.key=value")
        parts = key.split(".")
        _check_override_key(parts, override)
        value = parse_yaml(text, f"override {override!r}")
        if len(parts) == 1:
            result[parts[0]] = value
        else:
            section = result.get(parts[0])
            result[parts[0]] = {**(section if isinstance(section, Mapping) else {}), parts[1]: value}
    return result


def load_config(path: str | Path | None = None, overrides: Sequence[str] = ()) -> Config:
    """Load a preset (path, or name in ``configs/``; None = ``default``) and apply overrides.

    The preset's keys are laid over the dataclass defaults, then the overrides over both.
    Raises ``FileNotFoundError`` for a missing file and ``ConfigError`` (a ``ValueError``) for
    bad YAML, unknown keys or bad values, naming the file or the dotted key.
    """
    if isinstance(overrides, str):
        raise TypeError("overrides must be a sequence of 'key=value' strings, not one string")
    file = _resolve_path(DEFAULT_PRESET if path is None else path)
    data = _read_yaml_file(file)
    try:
        base = config_from_dict(data)
    except ConfigError as err:
        raise ConfigError(f"{file}: {err}") from err
    return config_from_dict(apply_overrides(config_to_dict(base), overrides))


def save_config(config: Config, path: str | Path) -> None:
    """Write the config as YAML (atomically, so a crash never leaves half a config)."""
    text = yaml.safe_dump(config_to_dict(config), sort_keys=False, default_flow_style=False)
    atomic_write_bytes(Path(path), text.encode("utf-8"))


def read_config(path: str | Path) -> Config:
    """Read a config file such as a run's ``config.yaml``; unlike ``load_config`` no preset is applied."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"config file not found: {path}")
    try:
        return config_from_dict(_read_yaml_file(path))
    except ConfigError as err:
        raise ConfigError(f"{path}: {err}") from err


def resolve_device(config: Config) -> torch.device:
    """The torch device of a run: ``auto`` is cuda when available, else cpu."""
    import torch

    if config.device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if config.device == "cuda" and not torch.cuda.is_available():
        raise ConfigError("device is cuda but CUDA is not available here; use device=cpu or device=auto")
    return torch.device(config.device)
