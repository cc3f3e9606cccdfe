"""Find and read configuration files: shipped names or paths, plain or ROS 2 parameter-file YAML.

Every description (model, road, controller, run) is referred to either by the name of a file
shipped in ``config/<kind>/`` (``quarter_car``) or by a path (``./my_car.yaml``). A file may be
plain YAML or a ROS 2 parameter file (``/**: {ros__parameters: {...}}`` or ``node_name:
{ros__parameters: {...}}``); the parameters are unwrapped so both read the same.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path
from typing import Any, Iterable, Mapping

import yaml

from .errors import ConfigError

KINDS = ("models", "roads", "controllers", "run")
_YAML11_FLOAT = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+$")


def config_root() -> Path:
    """The shipped config/ folder: the source tree's, or share/ride_sim/config when installed."""
    env = os.environ.get("RIDE_SIM_CONFIG_DIR")
    if env:
        return Path(env)
    here = Path(__file__).resolve().parent
    source_tree = here.parent / "config"
    if (source_tree / "models").is_dir():
        return source_tree
    # Installed: <prefix>/lib/pythonX.Y/site-packages/ride_sim -> <prefix>/share/ride_sim/config
    for parent in here.parents:
        candidate = parent / "share" / "ride_sim" / "config"
        if (candidate / "models").is_dir():
            return candidate
    return source_tree


def shipped_names(kind: str) -> list[str]:
    """Names of the shipped descriptions of one kind (``models``, ``roads``, ...)."""
    folder = config_root() / kind
    return sorted(p.stem for p in folder.glob("*.yaml")) if folder.is_dir() else []


def resolve(kind: str, name_or_path: str | os.PathLike) -> Path:
    """The file for a shipped name or a path; a clear error when it is neither."""
    text = os.fspath(name_or_path)
    path = Path(text).expanduser()
    if path.suffix in (".yaml", ".yml") or os.sep in text or path.exists():
        if not path.is_file():
            raise ConfigError(f"no such file '{text}'", source=kind[:-1] if kind.endswith("s") else kind)
        return path
    shipped = config_root() / kind / f"{text}.yaml"
    if shipped.is_file():
        return shipped
    names = ", ".join(shipped_names(kind)) or "none"
    raise ConfigError(f"unknown {kind[:-1]} '{text}' (shipped: {names}; or give a path to a .yaml file)")


def unwrap_ros_parameters(data: Any) -> Any:
    """Strip the ROS 2 parameter-file wrapper when present, keeping the parameters only."""
    if isinstance(data, Mapping) and len(data) == 1:
        (only,) = data.values()
        if isinstance(only, Mapping) and set(only) == {"ros__parameters"}:
            return only["ros__parameters"]
    return data


def load_yaml(path: str | os.PathLike) -> dict:
    """Read a YAML mapping (plain or ROS parameter file); one-line error on any problem."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"cannot read ({exc.strerror})", source=str(path)) from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}: " if mark is not None else ""
        problem = getattr(exc, "problem", None) or "invalid YAML"
        raise ConfigError(f"{where}{problem}", source=str(path)) from None
    data = unwrap_ros_parameters(data)
    if not isinstance(data, dict):
        raise ConfigError("expected a YAML mapping at the top level", source=str(path))
    return data


def load(kind: str, name_or_path: str | os.PathLike) -> tuple[dict, Path]:
    """Resolve and read one description; returns (data, path)."""
    path = resolve(kind, name_or_path)
    return load_yaml(path), path


class Section:
    """Strict, typed access to one mapping of a config file, with errors naming file and key.

    >>> s = Section({"mass_kg": 60}, source="car.yaml", prefix="bodies.wheel")
    >>> s.positive("mass_kg")
    60.0
    """

    def __init__(self, data: Mapping, *, source: str, prefix: str = ""):
        if not isinstance(data, Mapping):
            raise ConfigError(f"expected a mapping, got {data!r}", source=source, key=prefix or None)
        self.data = data
        self.source = source
        self.prefix = prefix
        self._used: set[str] = set()

    def key(self, name: str) -> str:
        return f"{self.prefix}.{name}" if self.prefix else name

    def error(self, name: str | None, message: str) -> ConfigError:
        return ConfigError(message, source=self.source, key=self.key(name) if name else self.prefix or None)

    def has(self, name: str) -> bool:
        return name in self.data

    def raw(self, name: str, default: Any = ...) -> Any:
        self._used.add(name)
        if name in self.data:
            return self.data[name]
        if default is ...:
            raise self.error(name, "missing")
        return default

    def number(self, name: str, default: Any = ..., *, minimum: float | None = None,
               exclusive_minimum: float | None = None, maximum: float | None = None) -> float:
        value = self.raw(name, default)
        if isinstance(value, str) and _YAML11_FLOAT.match(value.strip()):
            value = float(value)  # PyYAML (YAML 1.1) reads 1.1e3 as a string; it is a number
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(name, f"expected a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise self.error(name, f"must be finite, got {value!r}")
        if minimum is not None and value < minimum:
            raise self.error(name, f"must be >= {minimum:g}, got {value:g}")
        if exclusive_minimum is not None and value <= exclusive_minimum:
            raise self.error(name, f"must be > {exclusive_minimum:g}, got {value:g}")
        if maximum is not None and value > maximum:
            raise self.error(name, f"must be <= {maximum:g}, got {value:g}")
        return value

    def positive(self, name: str, default: Any = ...) -> float:
        return self.number(name, default, exclusive_minimum=0.0)

    def non_negative(self, name: str, default: Any = ...) -> float:
        return self.number(name, default, minimum=0.0)

    def integer(self, name: str, default: Any = ..., *, minimum: int | None = None) -> int:
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"expected a whole number, got {value!r}")
        if minimum is not None and value < minimum:
            raise self.error(name, f"must be >= {minimum}, got {value}")
        return value

    def string(self, name: str, default: Any = ..., *, choices: Iterable[str] | None = None) -> str:
        value = self.raw(name, default)
        if not isinstance(value, str):
            raise self.error(name, f"expected a string, got {value!r}")
        if choices is not None:
            choices = list(choices)
            if value not in choices:
                raise self.error(name, f"unknown value '{value}' (choose from {', '.join(choices)})")
        return value

    def boolean(self, name: str, default: Any = ...) -> bool:
        value = self.raw(name, default)
        if not isinstance(value, bool):
            raise self.error(name, f"expected true or false, got {value!r}")
        return value

    def section(self, name: str, default: Any = ...) -> "Section":
        value = self.raw(name, default)
        return Section(value if value is not None else {}, source=self.source, prefix=self.key(name))

    def sections(self, name: str, default: Any = ...) -> dict[str, "Section"]:
        """A mapping of named sub-sections (``bodies: {wheel: {...}, body: {...}}``)."""
        parent = self.section(name, default)
        return {str(k): Section(v, source=self.source, prefix=parent.key(str(k))) for k, v in parent.data.items()}

    def finish(self) -> None:
        """Refuse keys nobody asked for (typos must not pass silently)."""
        unknown = [k for k in self.data if k not in self._used]
        if unknown:
            raise self.error(str(unknown[0]), f"unknown key (allowed: {', '.join(sorted(self._used)) or 'none'})")
