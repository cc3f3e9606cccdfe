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
from typing import Any, Iterable, Mapping, Sequence

import yaml

from ride_sim.core.errors import ConfigError

KINDS = ("models", "roads", "controllers", "run")
_YAML11_FLOAT = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+$")


def config_root() -> Path:
    """The shipped config/ folder: the source tree's, or share/ride_sim/config when installed."""
    env = os.environ.get("RIDE_SIM_CONFIG_DIR")
    if env:
        return Path(env)
    here = Path(__file__).resolve().parents[1]  # the ride_sim package folder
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
            what = (
                ("is a folder, not a file" if path.is_dir() else "is not a regular file")
                if path.exists()
                else "no such file"
            )
            raise ConfigError(
                f"'{text}' {what}" if path.exists() else f"{what} '{text}'",
                source=kind[:-1] if kind.endswith("s") else kind,
            )
        return path
    shipped = config_root() / kind / f"{text}.yaml"
    if shipped.is_file():
        return shipped
    from difflib import get_close_matches

    known = shipped_names(kind)
    close = get_close_matches(text, known, n=1)
    hint = f": did you mean '{close[0]}'?" if close else ""
    raise ConfigError(
        f"unknown {kind[:-1]} '{text}'{hint} (shipped: {', '.join(known) or 'none'}; "
        "or give a path to a .yaml file)"
    )


def unwrap_ros_parameters(data: Any) -> Any:
    """Strip the ROS 2 parameter-file wrapper when present, keeping the parameters only."""
    if isinstance(data, Mapping) and len(data) == 1:
        (only,) = data.values()
        if isinstance(only, Mapping) and set(only) == {"ros__parameters"}:
            return only["ros__parameters"]
    return data


# Limits of the YAML a user gives (files, --set values, a bag's run configuration): an alias bomb
# (9 aliases of 9 aliases ... expands to 9^9 nodes from a few hundred bytes) or 5,000 nested
# brackets must be a one-line error in milliseconds, not minutes of work and MemoryError or
# RecursionError. The shipped configuration uses no aliases at all and nests 7 levels deep.
MAX_YAML_BYTES = 1024 * 1024
MAX_YAML_DEPTH = 100
MAX_YAML_ALIASES = 100
MAX_YAML_NODES = 100_000  # after expanding every alias


def read_text_file(
    path: str | os.PathLike, *, max_bytes: int = MAX_YAML_BYTES, what: str = "file"
) -> str:
    """The UTF-8 text of a regular file of at most ``max_bytes``.

    Args:
        path: the file.
        max_bytes: the largest size taken, bytes.
        what: what the file is, for messages ("file", "model file", ...).

    Raises:
        ConfigError: one line naming the file when it cannot be read, is not a regular file, is
            too large, is binary or not UTF-8.
    """
    import stat

    path = Path(path)
    source = str(path)
    try:
        info = os.stat(path)  # before opening: opening a FIFO would wait for a writer
        if stat.S_ISDIR(info.st_mode):
            raise ConfigError(f"is a folder, not a {what}", source=source)
        if not stat.S_ISREG(info.st_mode):
            raise ConfigError(f"not a regular file (a {what} must be one)", source=source)
        if info.st_size > max_bytes:
            raise ConfigError(
                f"is {info.st_size:,} bytes: a {what} may have at most {max_bytes:,}", source=source
            )
        with open(path, "rb") as f:
            data = f.read(max_bytes + 1)
    except FileNotFoundError:
        raise ConfigError(f"no such {what}", source=source) from None
    except IsADirectoryError:
        raise ConfigError(f"is a folder, not a {what}", source=source) from None
    except OSError as exc:
        raise ConfigError(f"cannot read ({exc.strerror or exc})", source=source) from None
    if len(data) > max_bytes:
        raise ConfigError(
            f"is more than {max_bytes:,} bytes: a {what} may have at most {max_bytes:,}",
            source=source,
        )
    if b"\x00" in data:
        raise ConfigError(
            f"binary data (a NUL byte at offset {data.index(bytes(1))}), not a text {what}",
            source=source,
        )
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise ConfigError(
            f"line {line}: byte {exc.start} is not UTF-8 text (a binary file?)", source=source
        ) from None
    return text


class _LimitedLoader(yaml.SafeLoader):
    """PyYAML's pure-Python safe loader, refusing deep nesting and too many aliases as it composes.

    The reference: what it refuses is refused with its message, what it reads is the document
    (:func:`_fast_read` reads what it would read, faster).
    """

    def __init__(self, stream: str, source: str):
        super().__init__(stream)
        self._source = source
        self._depth = 0
        self._aliases = 0
        self._nodes = 0  # composed, aliases not counted

    def _refuse(self, message: str) -> ConfigError:
        mark = self.peek_event().start_mark if self.check_event() else None
        where = f"line {mark.line + 1}: " if mark is not None else ""
        return ConfigError(f"{where}{message}", source=self._source)

    def compose_node(self, parent, index):  # noqa: D401 - PyYAML API
        if self.check_event(yaml.AliasEvent):
            self._aliases += 1
            if self._aliases > MAX_YAML_ALIASES:
                raise self._refuse(f"more than {MAX_YAML_ALIASES} aliases (*name): refused")
            return super().compose_node(parent, index)
        self._depth += 1
        self._nodes += 1
        try:
            if self._depth > MAX_YAML_DEPTH:
                raise self._refuse(f"nested more than {MAX_YAML_DEPTH} levels deep: refused")
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def compose_mapping_node(self, anchor):  # noqa: D401 - PyYAML API
        # a key given twice is a mistake (PyYAML keeps the last one silently). Checked as composed,
        # before merge keys (<<) are expanded: a key may still override one that << brings in.
        node = super().compose_mapping_node(anchor)
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge" or not isinstance(
                key_node, yaml.ScalarNode
            ):
                continue
            key = (
                self.construct_scalar(key_node)
                if key_node.tag == "tag:yaml.org,2002:str"
                else self.construct_object(key_node, deep=False)
            )
            line = key_node.start_mark.line + 1
            if key in seen:
                raise ConfigError(
                    f"line {line}: key '{key_node.value}' given twice (first on line {seen[key]}; "
                    "each key once)",
                    source=self._source,
                )
            seen[key] = line
        return node

    def construct_object(self, node, deep=False):  # noqa: D401 - PyYAML API
        # a value its tag cannot make (!!int x, a date 2001-13-45) raised ValueError and others:
        # one line
        try:
            return super().construct_object(node, deep=deep)
        except ConfigError:
            raise
        except (ValueError, TypeError, KeyError, AttributeError, OverflowError) as exc:
            what = f"'{node.value}'" if isinstance(node, yaml.ScalarNode) else "this value"
            why = f" ({exc})" if type(exc) is ValueError else ""
            raise ConfigError(
                f"line {node.start_mark.line + 1}: {what} is not a valid "
                f"{node.tag.rsplit(':', 1)[-1]}{why}",
                source=self._source,
            ) from None

    def fetch_flow_collection_start(self, TokenClass):  # noqa: N803 - PyYAML API
        # the scanner's work per token grows with the open brackets: refuse them as they are read
        if self.flow_level >= MAX_YAML_DEPTH:
            raise ConfigError(
                f"line {self.line + 1}: nested more than {MAX_YAML_DEPTH} levels deep: refused",
                source=self._source,
            )
        super().fetch_flow_collection_start(TokenClass)


try:
    from yaml.cyaml import CSafeLoader as _CSafeLoader  # PyYAML built with libyaml (its wheels are)
except ImportError:  # PyYAML without libyaml: the pure loader alone
    _CSafeLoader = None

_MERGE_TAG = "tag:yaml.org,2002:merge"
_STR_TAG = "tag:yaml.org,2002:str"


def _fast_read(text: str, source: str, decimal_only: bool) -> Any:
    """The document of ``text`` as libyaml composes it and PyYAML's constructor builds it.

    libyaml's scanner, parser and composer run in C, several times faster than the pure loader
    (bench/DESIGN_NOTES.md, "ride_sim.core.config: the libyaml fast path"). The document is
    returned when the pure loader would read it; otherwise ConfigError or another exception is
    raised, and :func:`safe_load_text` reads the text again with the pure loader, for its
    message.

    libyaml's composer cannot be hooked, so the checks that :class:`_LimitedLoader` makes while
    composing (depth, aliases, keys given twice) are made here on the composed nodes, in the order
    they were composed. An alias is a second reference to its anchor's node, so an alias bomb
    stays as small as its text, and libyaml refuses more than 1,000 levels of nesting itself.
    test/ride_sim/core/test_config.py checks that both loaders read the shipped files alike and
    that this reads none of the hostile or mistaken documents the pure loader refuses.
    """
    loader = _CSafeLoader(text)
    try:
        root = loader.get_single_node()
        if root is None:
            return None
        # the composing order (depth first, keys before values, in the document's order): the first
        # reference to a node is where it was composed, every later one an alias
        seen: set[int] = set()
        aliases = nodes = 0
        stack: list[tuple[yaml.Node, int]] = [(root, 1)]
        while stack:
            node, depth = stack.pop()
            if id(node) in seen:
                aliases += 1
                if aliases > MAX_YAML_ALIASES:
                    raise ConfigError("too many aliases", source=source)
                continue
            seen.add(id(node))
            nodes += 1
            if depth > MAX_YAML_DEPTH:
                raise ConfigError("nested too deeply", source=source)
            if isinstance(node, yaml.MappingNode):
                keys: set = set()
                for key_node, _ in node.value:
                    if key_node.tag == _MERGE_TAG or not isinstance(key_node, yaml.ScalarNode):
                        continue
                    key = (
                        loader.construct_scalar(key_node)
                        if key_node.tag == _STR_TAG
                        else loader.construct_object(key_node, deep=False)
                    )
                    if key in keys:
                        raise ConfigError("a key given twice", source=source)
                    keys.add(key)
                for key_node, value_node in reversed(node.value):
                    stack.append((value_node, depth + 1))
                    stack.append((key_node, depth + 1))
            elif isinstance(node, yaml.SequenceNode):
                stack.extend((child, depth + 1) for child in reversed(node.value))
        if aliases or nodes > MAX_YAML_NODES:
            _check_expansion(root, source)
        if decimal_only:
            _check_decimal(root, source)
        return loader.construct_document(root)
    finally:
        loader.dispose()


def _check_expansion(root: yaml.Node, source: str) -> None:
    """Refuse a document whose aliases expand to over MAX_YAML_NODES nodes, or that holds itself."""
    sizes: dict[int, int] = {}
    on_path: set[int] = set()
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, done = stack.pop()
        key = id(node)
        if done:
            on_path.discard(key)
            children = _children(node)
            sizes[key] = 1 + sum(sizes[id(c)] for c in children)
            if sizes[key] > MAX_YAML_NODES:
                raise ConfigError(
                    f"line {node.start_mark.line + 1}: its aliases expand to more than "
                    f"{MAX_YAML_NODES:,} values (an alias bomb?): refused",
                    source=source,
                )
            continue
        if key in sizes:
            continue
        if key in on_path:
            raise ConfigError(
                f"line {node.start_mark.line + 1}: an alias refers to the collection it is in: "
                f"refused",
                source=source,
            )
        on_path.add(key)
        stack.append((node, True))
        stack.extend((c, False) for c in _children(node) if id(c) not in sizes)


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    if isinstance(node, yaml.MappingNode):
        return [part for pair in node.value for part in pair]
    return []


# numbers of a --set value: plain decimal (16, -0.5, 1.5e3). YAML 1.1 also reads 0x10 (16), 010
# (8), 0b11, 1_000 and 1:30 (90) as numbers, .inf and .nan as floats: a typo must not become a
# value.
_DECIMAL = re.compile(r"^[-+]?(?:(?:0|[1-9]\d*)(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?$")
_NUMBER_LIKE = re.compile(
    r"^[-+]?(?:0[xob][0-9a-f_]*|\.?inf(?:inity)?|\.?nan|[0-9][0-9_:]*(?:\.[0-9_]*)?(?:e[-+]?[0-9_]+)?)$",
    re.IGNORECASE,
)
_NUMBER_TAGS = ("tag:yaml.org,2002:int", "tag:yaml.org,2002:float")
DECIMAL_FORM = "write numbers in decimal, e.g. 16, -0.5 or 1.5e3"


def _check_decimal(node: yaml.Node, source: str) -> None:
    """Refuse a plain scalar that YAML reads as a number but is not written in decimal.

    Also one that looks like a number and is not one (0o17, inf).
    """
    stack = [node]
    while stack:
        n = stack.pop()
        if isinstance(n, yaml.ScalarNode):
            # a plain scalar: style None from the pure loader, '' from libyaml
            if (
                not n.style
                and (n.tag in _NUMBER_TAGS or _NUMBER_LIKE.match(n.value))
                and not _DECIMAL.match(n.value)
            ):
                raise ConfigError(
                    f"'{n.value}' is not a decimal number ({DECIMAL_FORM}; quote it for a string)",
                    source=source,
                )
        else:
            stack.extend(_children(n))


def safe_load_text(text: str, source: str, *, decimal_only: bool = False) -> Any:
    """``yaml.safe_load`` with limits (size, depth, aliases, expansion).

    Read with libyaml when PyYAML has it (:func:`_fast_read`), and with the pure-Python loader
    otherwise, or when the fast one refuses the text: what is refused, and every message, is the
    pure loader's.

    Args:
        text: the YAML text.
        source: where it came from, for messages.
        decimal_only: numbers must be written in decimal (``--set`` values; see
            :data:`DECIMAL_FORM`).

    Returns:
        The document (None for an empty one).

    Raises:
        ConfigError: one line naming ``source`` (and the line) for anything refused.
    """
    if len(text) > MAX_YAML_BYTES:
        raise ConfigError(
            f"{len(text):,} characters of YAML: at most {MAX_YAML_BYTES:,} are read", source=source
        )
    if _CSafeLoader is not None and not yaml.reader.Reader.NON_PRINTABLE.search(text):
        try:
            return _fast_read(text, source, decimal_only)
        except Exception:  # refused: the pure loader below says why, in its words
            pass
    return _read(_LimitedLoader, text, source, decimal_only)


def _read(loader_class: type, text: str, source: str, decimal_only: bool) -> Any:
    """One document of ``text`` read by one of the two loaders, with the checks after composing."""
    try:
        loader = loader_class(text, source)
    except yaml.reader.ReaderError as exc:  # a control character anywhere in the text
        line = text[: exc.position].count("\n") + 1
        raise ConfigError(
            f"line {line}: character {exc.character:#04x}: {exc.reason}", source=source
        ) from None
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        if loader._aliases or loader._nodes > MAX_YAML_NODES:
            # without aliases the nodes are a tree of the nodes composed: nothing to expand
            _check_expansion(node, source)
        if decimal_only:
            _check_decimal(node, source)
        return loader.construct_document(node)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}: " if mark is not None else ""
        problem = getattr(exc, "problem", None) or getattr(exc, "reason", None) or "invalid YAML"
        raise ConfigError(f"{where}{problem}", source=source) from None
    except RecursionError:  # should not happen below MAX_YAML_DEPTH; never a traceback
        raise ConfigError(
            f"nested too deeply (more than {MAX_YAML_DEPTH} levels)", source=source
        ) from None
    finally:
        loader.dispose()


def load_yaml(path: str | os.PathLike) -> dict:
    """Read a YAML mapping (plain or ROS parameter file); one-line error on any problem.

    Refused with the file named: a file that cannot be read, is not a regular file, is larger
    than 1 MiB, is binary or not UTF-8; YAML nested more than 100 levels, with more than 100
    aliases, whose aliases expand to more than 100,000 values, or that refers to itself.
    """
    path = Path(path)
    data = safe_load_text(read_text_file(path, what="YAML file"), str(path))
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

    Every accessor raises a one-line :class:`ConfigError` naming the file and the dotted key when
    the key is missing (and has no default) or its value is not what is asked for; ``default``
    ``...`` means the key is required.

    >>> s = Section({"mass_kg": 60}, source="car.yaml", prefix="bodies.wheel")
    >>> s.positive("mass_kg")
    60.0

    Args:
        data: the mapping.
        source: the file (or other origin) for messages.
        prefix: the dotted key of this mapping in the file ("" at the top).

    Raises:
        ConfigError: ``data`` is not a mapping.
    """

    def __init__(self, data: Mapping, *, source: str, prefix: str = ""):
        if not isinstance(data, Mapping):
            raise ConfigError(
                f"expected a mapping, got {data!r}", source=source, key=prefix or None
            )
        self.data = data
        self.source = source
        self.prefix = prefix
        self._used: set[str] = set()

    def key(self, name: str) -> str:
        """The dotted key of ``name`` in the file."""
        return f"{self.prefix}.{name}" if self.prefix else name

    def error(self, name: str | None, message: str) -> ConfigError:
        """A ConfigError naming the file and key ``name`` (None: this section's own key)."""
        return ConfigError(
            message, source=self.source, key=self.key(name) if name else self.prefix or None
        )

    def has(self, name: str) -> bool:
        """Whether the key is given (it is not marked as used)."""
        return name in self.data

    def raw(self, name: str, default: Any = ...) -> Any:
        """The value as read, or ``default``; the key is marked as used (see :meth:`finish`)."""
        self._used.add(name)
        if name in self.data:
            return self.data[name]
        if default is ...:
            raise self.error(name, "missing")
        return default

    def number(
        self,
        name: str,
        default: Any = ...,
        *,
        minimum: float | None = None,
        exclusive_minimum: float | None = None,
        maximum: float | None = None,
    ) -> float:
        """A finite number as a float (``1.5e3`` written without a dot too), within the bounds."""
        value = self.raw(name, default)
        value = yaml11_number(value)  # PyYAML (YAML 1.1) reads 1.1e3 as a string; it is a number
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
        """A finite number > 0."""
        return self.number(name, default, exclusive_minimum=0.0)

    def non_negative(self, name: str, default: Any = ...) -> float:
        """A finite number >= 0."""
        return self.number(name, default, minimum=0.0)

    def integer(self, name: str, default: Any = ..., *, minimum: int | None = None) -> int:
        """A whole number (an int, not a bool or float), at least ``minimum``.

        The parameter table's rule (:func:`ride_sim.core.parameters.whole_number`).
        """
        from ride_sim.core.parameters import whole_number

        value = self.raw(name, default)
        return whole_number(value, source=self.source, key=self.key(name), minimum=minimum)

    def string(self, name: str, default: Any = ..., *, choices: Iterable[str] | None = None) -> str:
        """A string, one of ``choices`` when given."""
        value = self.raw(name, default)
        if not isinstance(value, str):
            raise self.error(name, f"expected a string, got {value!r}")
        if choices is not None:
            choices = list(choices)
            if value not in choices:
                raise self.error(
                    name, f"unknown value '{value}' (choose from {', '.join(choices)})"
                )
        return value

    def boolean(self, name: str, default: Any = ...) -> bool:
        """``true`` or ``false``."""
        value = self.raw(name, default)
        if not isinstance(value, bool):
            raise self.error(name, f"expected true or false, got {value!r}")
        return value

    def section(self, name: str, default: Any = ...) -> "Section":
        """A sub-mapping as a Section of its own (an empty one for a null value)."""
        value = self.raw(name, default)
        return Section(
            value if value is not None else {}, source=self.source, prefix=self.key(name)
        )

    def sections(self, name: str, default: Any = ...) -> dict[str, "Section"]:
        """A mapping of named sub-sections (``bodies: {wheel: {...}, body: {...}}``)."""
        parent = self.section(name, default)
        return {
            str(k): Section(v, source=self.source, prefix=parent.key(str(k)))
            for k, v in parent.data.items()
        }

    def finish(self) -> None:
        """Refuse keys nobody asked for (typos must not pass silently)."""
        unknown = [k for k in self.data if k not in self._used]
        if unknown:
            raise self.error(
                str(unknown[0]), f"unknown key (allowed: {', '.join(sorted(self._used)) or 'none'})"
            )


def yaml11_number(value: Any) -> Any:
    """``value``, or the float a string such as ``1.5e3`` stands for.

    PyYAML, a YAML 1.1 reader, leaves an exponent without a dot or sign as a string; YAML 1.2
    and every model key that takes a number read it as one.
    """
    if isinstance(value, str) and _YAML11_FLOAT.match(value.strip()):
        return float(value)
    return value


def parse_overrides(pairs: Sequence[str] | None) -> dict[str, Any]:
    """``KEY=VALUE`` pairs (VALUE read as YAML: numbers, booleans, strings) to a dict.

    Numbers must be decimal (``0x10``, ``010``, ``1_000``, ``.inf`` are refused, naming the key),
    and a key given twice is refused.
    """
    result: dict[str, Any] = {}
    for pair in pairs or ():
        if "=" not in pair:
            raise ConfigError(f"expected KEY=VALUE, got '{pair}'", source="argument", key="--set")
        key, value = pair.split("=", 1)
        if not key.strip():
            raise ConfigError(f"empty KEY in '{pair}'", source="argument", key="--set")
        if key.strip() in result:
            raise ConfigError(
                f"'{key.strip()}' given twice (each key once)", source="argument", key="--set"
            )
        result[key.strip()] = safe_load_text(
            value, f"argument: --set {key.strip()}", decimal_only=True
        )
    return result
