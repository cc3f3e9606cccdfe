"""ride_sim.core.config: the one YAML loader every user file goes through, safe against hostile input."""

from __future__ import annotations

import os
import tracemalloc
from pathlib import Path

import pytest
import yaml
from yaml_inputs import alias_bomb

from ride_sim.core import config
from ride_sim.core.errors import ConfigError


def write(tmp_path, name, data):
    path = tmp_path / name
    (path.write_bytes if isinstance(data, bytes) else path.write_text)(data)
    return path


def test_every_shipped_file_loads_as_plain_pyyaml_reads_it():
    files = sorted(config.config_root().rglob("*.yaml"))
    assert len(files) > 20
    for path in files:
        assert config.load_yaml(path) == config.unwrap_ros_parameters(yaml.safe_load(path.read_text())), path


def refused_within_memory(path, bytes_limit=20 << 20):
    """The ConfigError that load_yaml raises for ``path``, checked to have been raised before the
    document was expanded: Python's allocations stay under ``bytes_limit`` on the way (an expanded
    alias bomb would need gigabytes). Memory, unlike time, does not depend on how busy the machine is."""
    tracemalloc.start()
    try:
        with pytest.raises(ConfigError) as err:
            config.load_yaml(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < bytes_limit, peak
    return err


def test_alias_bomb_is_refused_before_it_expands(tmp_path):
    path = write(tmp_path, "bomb.yaml", alias_bomb())
    err = refused_within_memory(path)
    assert str(path) in str(err.value) and "alias" in str(err.value) and "\n" not in str(err.value)


def test_a_few_aliases_are_fine_and_too_many_are_refused(tmp_path):
    ok = config.load_yaml(write(tmp_path, "ok.yaml", "base: &b {mass_kg: 3}\nwheel: *b\nbody: *b\n"))
    assert ok["wheel"] == ok["body"] == {"mass_kg": 3}
    many = "x: &x 1\ny: [" + ", ".join(["*x"] * (config.MAX_YAML_ALIASES + 1)) + "]\n"
    with pytest.raises(ConfigError, match="more than 100 aliases"):
        config.load_yaml(write(tmp_path, "many.yaml", many))


def test_recursive_alias_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="refers to the collection it is in"):
        config.load_yaml(write(tmp_path, "self.yaml", "a: &a [1, *a]\n"))


@pytest.mark.parametrize("text", ["[" * 5000 + "]" * 5000, "{a: " * 5000 + "1" + "}" * 5000,
                                  "".join("  " * i + f"k{i}:\n" for i in range(150)) + "  " * 150 + "v\n"])
def test_deep_nesting_is_refused_before_it_is_built(tmp_path, text):
    path = write(tmp_path, "deep.yaml", text)
    err = refused_within_memory(path)
    assert str(path) in str(err.value) and "nested more than 100 levels" in str(err.value)


def test_nesting_up_to_the_limit_loads(tmp_path):
    data = config.safe_load_text("a: " + "[" * 90 + "]" * 90, "x")
    assert isinstance(data["a"], list)


@pytest.mark.parametrize("data, words", [
    (bytes(range(256)) * 4, ["binary data", "NUL byte"]),
    (b"bodies:\n  w: {mass_kg: 3}\n\xff\xfe\n", ["line 3", "not UTF-8"]),
    ("a: \x07bell\n", ["special characters"]),
])
def test_binary_or_undecodable_files_are_one_line(tmp_path, data, words):
    path = write(tmp_path, "m.yaml", data)
    with pytest.raises(ConfigError) as err:
        config.load_yaml(path)
    text = str(err.value)
    assert text.startswith(str(path)) and "\n" not in text
    for word in words:
        assert word in text


def test_files_too_large_folders_and_fifos_are_refused_without_reading(tmp_path):
    big = write(tmp_path, "big.yaml", "a: " + "x" * config.MAX_YAML_BYTES + "\n")
    with pytest.raises(ConfigError, match="at most 1,048,576"):
        config.load_yaml(big)
    with pytest.raises(ConfigError, match="is a folder"):
        config.load_yaml(tmp_path)
    fifo = tmp_path / "pipe.yaml"
    os.mkfifo(fifo)
    with pytest.raises(ConfigError, match="not a regular file"):  # and does not wait for a writer
        config.load_yaml(fifo)
    with pytest.raises(ConfigError, match="not a regular file"):
        config.resolve("models", str(fifo))
    with pytest.raises(ConfigError, match="is a folder, not a file"):
        config.resolve("models", str(tmp_path))


def test_unreadable_file_is_one_line(tmp_path, monkeypatch):
    path = write(tmp_path, "m.yaml", "a: 1\n")
    real_open = open

    def deny(file, *args, **kwargs):
        if os.fspath(file) == str(path):
            raise PermissionError(13, "Permission denied", str(path))
        return real_open(file, *args, **kwargs)

    monkeypatch.setattr("builtins.open", deny)
    with pytest.raises(ConfigError, match=r"m\.yaml: cannot read \(Permission denied\)"):
        config.load_yaml(path)


def test_text_values_go_through_the_same_limits():
    assert config.safe_load_text("[1, 2]", "argument") == [1, 2]
    with pytest.raises(ConfigError, match="argument: --set x: .*alias"):
        config.safe_load_text(alias_bomb().replace("\n", ", ").join("{}"), "argument: --set x")
    with pytest.raises(ConfigError, match="found undefined alias"):
        config.safe_load_text("*nothing", "argument")


# -- issue 30, item 8: duplicate keys, numbers that are not decimal ------------------------------

TWICE = [
    ("a: 1\nb: 2\na: 3\n", 3, 1, "a"),
    ("bodies:\n  w: {mass_kg: 1}\n  w: {mass_kg: 2}\n", 3, 2, "w"),
    ("x: {p: 1, q: 2, p: 3}\n", 1, 1, "p"),
    ("l:\n  - {k: 1}\n  - k: 1\n    k: 2\n", 4, 3, "k"),
    ("true: 1\nyes: 2\n", 2, 1, "yes"),  # the same key (True) written twice
]


@pytest.mark.parametrize("text, line, first, key", TWICE)
def test_a_key_given_twice_is_refused_naming_it_and_both_lines(tmp_path, text, line, first, key):
    path = write(tmp_path, "twice.yaml", text)
    with pytest.raises(ConfigError) as err:
        config.load_yaml(path)
    assert str(err.value) == f"{path}: line {line}: key '{key}' given twice (first on line {first}; each key once)"
    assert yaml.safe_load(text) is not None  # what PyYAML alone accepts (the last one wins)


def test_keys_alike_only_in_text_and_merge_overrides_are_not_duplicates(tmp_path):
    assert config.load_yaml(write(tmp_path, "a.yaml", "1: a\n'1': b\n")) == {1: "a", "1": "b"}
    merged = "base: &b {m: 1, n: 2}\nnew:\n  <<: *b\n  m: 5\n"
    assert config.load_yaml(write(tmp_path, "b.yaml", merged))["new"] == {"m": 5, "n": 2}


@pytest.mark.parametrize("value", ["0x10", "010", "0o17", "0b11", "1_000", "1:30", ".inf", "-.inf", ".nan", "inf",
                                   "nan", "Infinity", "{mass_kg: 0x10}", "[1, 0x2]"])
def test_set_numbers_must_be_decimal(value):
    with pytest.raises(ConfigError) as err:
        config.parse_overrides([f"bodies.body.mass_kg={value}"])
    message = str(err.value)
    assert message.startswith("argument: --set bodies.body.mass_kg: '") and "is not a decimal number" in message
    assert "e.g. 16, -0.5 or 1.5e3" in message


def test_set_decimal_numbers_strings_and_quoted_values_pass():
    got = config.parse_overrides(["a=16", "b=-0.5", "c=1.5e3", "d=.5", "e=+2", "f=0", "g=rigid", "h='0x10'",
                                  "i={x: 1.0e+3}", "j=true"])
    assert got == {"a": 16, "b": -0.5, "c": "1.5e3", "d": 0.5, "e": 2, "f": 0, "g": "rigid", "h": "0x10",
                   "i": {"x": 1000.0}, "j": True}
    assert config.Section({"c": got["c"]}, source="s").number("c") == 1500.0  # 1.5e3 is a number where one is read
    with pytest.raises(ConfigError, match="'a' given twice"):
        config.parse_overrides(["a=1", "a=2"])


# -- issue 28, item 4: libyaml reads what the pure loader would, the pure loader says what is wrong --

def typed(value):
    """A document with the type of every value and the order of every key: 1, 1.0 and True differ."""
    if isinstance(value, dict):
        return ("dict", [(typed(k), typed(v)) for k, v in value.items()])
    if isinstance(value, list):
        return ("list", [typed(v) for v in value])
    return (type(value).__name__, value)


def pure(text, *, decimal_only=False):
    """What the pure loader alone makes of ``text``: ("doc", typed document) or ("error", message)."""
    try:
        return "doc", typed(config._read(config._LimitedLoader, text, "f.yaml", decimal_only))
    except ConfigError as exc:
        return "error", str(exc)


def fast(text, *, decimal_only=False):
    """What libyaml's reading alone makes of it: ("doc", typed document) or ("refused", None)."""
    try:
        return "doc", typed(config._fast_read(text, "f.yaml", decimal_only))
    except Exception:  # noqa: BLE001 - any refusal: safe_load_text then asks the pure loader
        return "refused", None


def answer(text, *, decimal_only=False):
    """What safe_load_text, the function every reader calls, answers."""
    try:
        return "doc", typed(config.safe_load_text(text, "f.yaml", decimal_only=decimal_only))
    except ConfigError as exc:
        return "error", str(exc)


def test_pyyaml_has_libyaml_here():
    # without it every file is read by the pure-Python loader: right, but 5x slower (model list)
    assert yaml.__with_libyaml__ and config._CSafeLoader is not None


def test_both_loaders_read_every_shipped_file_alike():
    files = sorted(config.config_root().rglob("*.yaml")) + sorted((Path(config.__file__).parents[1] / "data").glob("*.yaml"))
    assert len(files) > 20
    for path in files:
        text = config.read_text_file(path)
        assert fast(text)[0] == "doc" and fast(text) == pure(text) == answer(text), path


REFUSED = [text for text, *_ in TWICE] + [
    alias_bomb(),
    "x: &x 1\ny: [" + ", ".join(["*x"] * (config.MAX_YAML_ALIASES + 1)) + "]\n",
    "a: &a [1, *a]\n",
    "[" * 5000 + "]" * 5000,  # libyaml refuses past 1,000 levels itself
    "{a: " * 5000 + "1" + "}" * 5000,
    "[" * 101 + "]" * 101,
    "a: " + "[" * 99 + "1" + "]" * 99,
    "a: " + "[" * 97 + "&x [[1]]" + "]" * 97 + "\nb: *x\n",  # too deep where composed, not where its alias is
    "[" + "[" * 97 + "&x [[1]]" + "]" * 97 + ", *x]",
    "{a: " * 101 + "1" + "}" * 101,
    "".join("  " * i + f"k{i}:\n" for i in range(150)) + "  " * 150 + "v\n",
    "".join("  " * i + f"k{i}:\n" for i in range(100)) + "  " * 100 + "v\n",
    "*nothing",
    "a: !!int x\n",
    "a: 2001-13-45\n",
    "a: !!bool 3\n",
    "a: !!timestamp x\n",
    "a: \x07bell\n",
    "a: [1, 2\n", "a: b: c\n", "a:\n\tb: 1\n", "- a\nb: 1\n", "a: 1\n---\nb: 2\n", "a: 'open\n", "? [1]\n: 2\n",
]


@pytest.mark.parametrize("text", REFUSED)
def test_what_the_pure_loader_refuses_libyaml_does_not_read_and_the_message_is_the_pure_one(text):
    refused = pure(text)
    assert refused[0] == "error" and fast(text) == ("refused", None) and answer(text) == refused


@pytest.mark.parametrize("text", ["[" * 99 + "]" * 99, "a: " + "[" * 98 + "1" + "]" * 98,
                                  "".join("  " * i + f"k{i}:\n" for i in range(99)) + "  " * 99 + "v\n",
                                  "x: &x 1\ny: [" + ", ".join(["*x"] * config.MAX_YAML_ALIASES) + "]\n",
                                  "base: &b {m: 1, n: 2}\nnew:\n  <<: *b\n  m: 5\n", "1: a\n'1': b\n",
                                  "a: &a {b: 1}\nc: [*a, *a]\n", ""])
def test_what_the_pure_loader_reads_at_its_limits_libyaml_reads_alike(text):
    assert fast(text)[0] == "doc" and fast(text) == pure(text) == answer(text)


@pytest.mark.parametrize("value", ["0x10", "010", ".inf", "{mass_kg: 0x10}", "[1, 0x2]", "1.5e3", "'0x10'", "rigid", "16"])
def test_both_loaders_read_set_values_alike(value):
    expected = pure(value, decimal_only=True)
    assert answer(value, decimal_only=True) == expected
    assert fast(value, decimal_only=True) == (expected if expected[0] == "doc" else ("refused", None))


def test_the_shipped_files_are_read_by_the_fast_loader_alone(monkeypatch):
    class Refuse:
        def __init__(self, *args):
            raise AssertionError("the pure loader was used")

    monkeypatch.setattr(config, "_LimitedLoader", Refuse)
    for path in sorted(config.config_root().rglob("*.yaml")):
        config.load_yaml(path)


def test_without_libyaml_the_pure_loader_reads_alone(monkeypatch, tmp_path):
    path = sorted(config.config_root().rglob("*.yaml"))[0]
    fast = config.load_yaml(path)
    monkeypatch.setattr(config, "_CSafeLoader", None)
    assert typed(config.load_yaml(path)) == typed(fast)
    text, line, first, key = TWICE[0]
    with pytest.raises(ConfigError, match=f"line {line}: key '{key}' given twice \\(first on line {first}"):
        config.load_yaml(write(tmp_path, "twice.yaml", text))


def test_many_values_without_aliases_are_refused_like_an_alias_bomb(monkeypatch):
    # without aliases the expansion check is skipped unless more nodes were composed than it allows.
    # At the shipped limit a document one value too large is read a second time by the pure-Python
    # loader (for its message), seconds of work; the count and both loaders' checks are the same at
    # a limit of 1,000, which both loaders read from the module at every call
    assert config.MAX_YAML_NODES == 100_000  # what load_yaml's docstring promises
    # and no other limit comes first: the largest list allowed fits in the largest text read
    assert len("[" + ", ".join(["1"] * (config.MAX_YAML_NODES - 1)) + "]") < config.MAX_YAML_BYTES
    monkeypatch.setattr(config, "MAX_YAML_NODES", 1000)
    many = "[" + ", ".join(["1"] * 1000) + "]"  # 1,001 nodes with the list itself
    with pytest.raises(ConfigError, match="expand to more than 1,000 values"):
        config.safe_load_text(many, "f.yaml")
    with pytest.raises(ConfigError, match="expand to more than 1,000 values"):  # the pure loader alone
        config._read(config._LimitedLoader, many, "f.yaml", False)
    assert len(config.safe_load_text("[" + ", ".join(["1"] * 999) + "]", "f.yaml")) == 999


@pytest.mark.parametrize("text, words", [("a: 2001-13-45\n", "line 1: '2001-13-45' is not a valid timestamp (month must be in 1..12)"),
                                         ("a: 1\nb: !!int x\n", "line 2: 'x' is not a valid int (invalid literal"),
                                         ("a: !!bool 3\n", "line 1: '3' is not a valid bool")])
def test_a_value_its_tag_cannot_make_is_one_line(tmp_path, text, words):
    path = write(tmp_path, "m.yaml", text)
    with pytest.raises(ConfigError) as err:
        config.load_yaml(path)
    assert str(err.value).startswith(f"{path}: {words}") and "\n" not in str(err.value)
