"""A model's description as its files give it, before assembly: parts included, and a summary.

:func:`expand_includes` merges the part files a model description lists under ``include``
(:func:`ride_sim.core.model.build_model` assembles the result). :func:`summarise` reads a model's
name, description and DOF count from its files alone, which is what ``ride-sim model list``
prints: no mass, stiffness or damping matrix is built and numpy is not imported, so the list
answers about as fast as ``--help`` (bench/RESULTS.md, section 9).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

from ride_sim.core import config as cfg
from ride_sim.core.errors import ConfigError

#: the keys of a body that each add a DOF to its vertical one (``z``): see
#: :class:`ride_sim.core.model.Body`
ROTATION_KEYS = ("pitch_inertia_kg_m2", "roll_inertia_kg_m2")


#: the parts read in this process, by file and its inode, size and modification time: a part that
#: several models include (the seed's vehicle and humans: 22 reads of 15 files for the 8 shipped
#: models) is parsed once, and an edited one again. What it holds is never handed out:
#: expand_includes takes a shallow copy, and merge_part deep-copies every section it merges.
_PARTS: dict[tuple[str, int, int, int], dict] = {}
_MAX_PARTS = 256


def _load_part(path: Path) -> dict:
    try:
        info = path.stat()
        key = (str(path.resolve()), info.st_ino, info.st_size, info.st_mtime_ns)
    except OSError:
        return cfg.load_yaml(path)  # its one-line error
    part = _PARTS.get(key)
    if part is None:
        part = cfg.load_yaml(path)
        if len(_PARTS) >= _MAX_PARTS:
            _PARTS.clear()
        _PARTS[key] = part
    return dict(part)


def merge_part(target: dict, part: Mapping, source: str) -> None:
    """Merge the sections of one included part into ``target``; refuse an entry defined twice."""
    for section, content in part.items():
        if section in ("name", "description"):
            continue
        if section not in target:
            target[section] = copy.deepcopy(content)
            continue
        if isinstance(content, Mapping) and isinstance(target[section], Mapping):
            for name, entry in content.items():
                if name in target[section]:
                    raise ConfigError(
                        f"'{name}' is defined twice (again in {source})",
                        source=source,
                        key=f"{section}.{name}",
                    )
                target[section][name] = copy.deepcopy(entry)
        else:
            raise ConfigError(
                "cannot merge this section from an included part", source=source, key=section
            )


def expand_includes(data: dict, path: Path | None, depth: int = 0) -> dict:
    """``data`` with the parts it lists under ``include`` (relative to ``path``) merged in."""
    includes = data.get("include") or []
    if not includes:
        return data
    source = str(path) if path else "model"
    if depth > 8:
        raise ConfigError("include nesting deeper than 8 (a cycle?)", source=source, key="include")
    if not isinstance(includes, list) or not all(isinstance(i, str) for i in includes):
        raise ConfigError("expected a list of part file paths", source=source, key="include")
    merged: dict = {}
    for rel in includes:
        part_path = (path.parent / rel) if path is not None else Path(rel)
        if not part_path.is_file():
            raise ConfigError(f"included part '{rel}' not found", source=source, key="include")
        part = expand_includes(_load_part(part_path), part_path, depth + 1)
        part.pop("include", None)
        merge_part(merged, part, str(part_path))
    own = {k: v for k, v in data.items() if k != "include"}
    # The including file may override parameters of its parts; other sections are merged.
    params = dict(merged.pop("parameters", {}) or {})
    params.update(own.pop("parameters", {}) or {})
    merge_part(merged, own, source)
    if params:
        merged["parameters"] = params
    for key in ("name", "description"):
        if key in data:
            merged[key] = data[key]
    return merged


@dataclass(frozen=True)
class ModelSummary:
    """What ``ride-sim model list`` shows of a model, read from its files without assembling it."""

    name: str
    description: str
    n_dof: int


def summarise(name_or_path: str | Path) -> ModelSummary:
    """Name, description and DOF count of a shipped model (by name) or a model file (by path).

    A body has one DOF (``z``) and one more for each of ``pitch_inertia_kg_m2`` and
    ``roll_inertia_kg_m2`` it gives: the count :attr:`ride_sim.core.model.Model.n_dof` of the
    assembled model (test/ride_sim/core/test_model_spec.py checks both agree on every shipped
    model). The values are not checked here: :func:`ride_sim.core.model.load_model` does that.
    """
    data, path = cfg.load("models", name_or_path)
    data = expand_includes(dict(data), path)
    root = cfg.Section(data, source=str(path))
    bodies = root.sections("bodies")
    n_dof = sum(1 + sum(body.has(key) for key in ROTATION_KEYS) for body in bodies.values())
    return ModelSummary(root.string("name", path.stem), root.string("description", ""), n_dof)
