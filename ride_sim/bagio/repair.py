"""Make a bag that was started, or damaged, readable again: ``ride-sim bag repair BAG``.

Like ``ros2 bag reindex``. A recorder killed with SIGKILL, or stopped by a full disk, leaves no
metadata.yaml, and an MCAP file without its summary and footer; a copy can be cut short, or
damaged anywhere. :func:`repair` keeps everything readable on both sides of any damage, gives an
MCAP file a complete summary (:mod:`~ride_sim.bagio.mcap_rebuild`), rolls a SQLite3 file's
unfinished transaction back, writes metadata.yaml (rosbag2 version 9) from what rosbags' reader
finds, and reads every message to check. Files are replaced only when the new one is complete;
original bytes that were not kept are kept beside the file. A bag that rosbags reads completely
is left as it is. What users see: docs/USAGE.md, "Bags"; the steps in full:
bench/DESIGN_NOTES.md, "ride_sim.bagio.repair: what a repair does".
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from ride_sim.core.errors import ConfigError, one_line
from ride_sim.bagio.layout import RESERVE_NAME, STORAGE_SUFFIX, remove_reserve
from ride_sim.bagio.mcap_map import describe_damage, map_mcap
from ride_sim.bagio.salvage import settle_sqlite, storage_files
from ride_sim.bagio.typestore import default_typestore

#: The custom_data key of a metadata.yaml that :func:`repair` wrote.
REPAIRED_KEY = "ride_sim.repaired"


@dataclass
class RepairResult:
    """What :func:`repair` found and did."""

    path: Path
    storage: str
    #: the bag opened with rosbags before (nothing was changed)
    was_readable: bool
    #: files were changed (a tail cut, a footer or metadata.yaml written)
    repaired: bool
    #: it opens with rosbags now
    readable: bool
    counts: dict[str, int] = field(default_factory=dict)
    actions: list[str] = field(default_factory=list)
    #: damage found (what was lost, what stays unreadable)
    problems: list[str] = field(default_factory=list)
    #: damaged byte ranges left out: (file name, start, end) in the original file
    damaged: list[tuple[str, int, int]] = field(default_factory=list)
    #: the original bytes that were not kept in the bag, moved aside (files next to the storage
    #: file)
    kept_aside: list[Path] = field(default_factory=list)

    @property
    def message_count(self) -> int:
        """Messages in the repaired bag, all topics."""
        return sum(self.counts.values())

    def line(self) -> str:
        """One line for a person, starting with the bag's path."""
        return f"{self.path}: {self.summary()}"

    def summary(self, verb: bool = True) -> str:
        """:meth:`line` without the path (``verb=False``: without 'repaired:' either)."""
        what = f"{self.message_count} messages on {len(self.counts)} topics"
        if self.was_readable:
            head = f"opens already ({what}); nothing to repair"
        elif self.readable:
            head = f"repaired: {what} readable" if verb else f"{what} readable"
        else:
            head = f"could not be made readable ({what} found)"
        details = self.actions + self.problems
        return head + (f"; {'; '.join(details)}" if details else "")


def _opens(path: Path) -> tuple[bool, dict[str, int]]:
    """Whether rosbags opens the bag folder; its counts when it does."""
    from rosbags.rosbag2 import Reader

    if not (path / "metadata.yaml").is_file():
        return False, {}
    try:
        reader = Reader(path)
        reader.open()
    except Exception:  # noqa: BLE001 - any failure to open means: needs repair
        return False, {}
    try:
        counts: dict[str, int] = {}
        for conn in reader.connections:
            counts[conn.topic] = counts.get(conn.topic, 0) + conn.msgcount
        return True, counts
    finally:
        reader.close()


def _qos_v9(profiles) -> list[dict]:
    """Rosbags Qos objects as rosbag2 version 9 metadata writes them."""

    def time(t) -> dict:
        return {"sec": int(t.sec), "nsec": int(t.nsec)}

    return [
        {
            "history": q.history.name.lower(),
            "depth": int(q.depth),
            "reliability": q.reliability.name.lower(),
            "durability": q.durability.name.lower(),
            "deadline": time(q.deadline),
            "lifespan": time(q.lifespan),
            "liveliness": q.liveliness.name.lower(),
            "liveliness_lease_duration": time(q.liveliness_lease_duration),
            "avoid_ros_namespace_conventions": bool(q.avoid_ros_namespace_conventions),
        }
        for q in profiles
    ]


def repair(path: str | os.PathLike, *, dry_run: bool = False) -> RepairResult:
    """Rebuild what a bag folder needs to open with rosbags (see the module docstring).

    ``dry_run``: only say what would be done. A path that is not a bag folder, or a bag that
    cannot be written, is a one-line ConfigError.
    """
    from rosbags.rosbag2 import Reader

    path = Path(path)
    if not path.exists():
        raise ConfigError("no such bag", source=str(path))
    if not path.is_dir():
        raise ConfigError(
            "not a bag folder (repair takes the folder that holds metadata.yaml and the "
            "storage files)",
            source=str(path),
        )
    try:
        files = storage_files(path)
    except OSError as exc:
        raise ConfigError(
            f"cannot read the bag folder ({exc.strerror or exc})", source=str(path)
        ) from None
    if not files:
        raise ConfigError("not a rosbag2 bag (no .mcap or .db3 file)", source=str(path))
    storages = {STORAGE_SUFFIX[f.suffix] for f in files}
    if len(storages) > 1:
        raise ConfigError(
            "holds both .mcap and .db3 files; a bag has one storage", source=str(path)
        )
    storage = storages.pop()

    opens, counts = _opens(path)
    result = RepairResult(path, storage, was_readable=opens, repaired=False, readable=opens)
    maps = {f: map_mcap(f) for f in files} if storage == "mcap" else {}
    listed = _listed_count(path)
    if opens and all(m.clean for m in maps.values()):
        result.counts = counts
        if (path / RESERVE_NAME).exists() and not dry_run:
            remove_reserve(path)
        return result
    result.was_readable = False

    topics: dict[tuple[str, str], dict] = {}
    file_infos = []
    start_ns, end_ns, total = None, None, 0
    for file in files:
        if not os.access(file, os.R_OK | (0 if dry_run else os.W_OK)):
            raise ConfigError(
                "cannot repair: the file is not " + ("readable" if dry_run else "writable"),
                source=str(file),
            )
        if storage == "mcap":
            m = maps[file]
            if not m.is_mcap:
                result.problems.extend(m.problems)
                continue
            if not m.clean:
                _repair_mcap_file(m, result, dry_run)
        else:
            journal = Path(str(file) + "-journal")
            if dry_run:
                if journal.exists():
                    result.actions.append(f"roll back the unfinished transaction of {file.name}")
            else:
                had_journal = journal.exists() and journal.stat().st_size > 0
                problem = settle_sqlite(file)
                if problem is not None:
                    result.problems.append(problem)
                if had_journal:
                    result.actions.append(f"rolled back the unfinished transaction of {file.name}")
        if dry_run:
            continue
        try:
            reader = Reader(file)
            reader.open()
        except Exception as exc:  # noqa: BLE001 - rosbags raises several types for a broken file
            result.problems.append(f"{file.name}: {one_line(exc) or type(exc).__name__}")
            continue
        try:
            n_file = 0
            for conn in reader.connections:
                key = (conn.topic, conn.msgtype)
                entry = topics.setdefault(
                    key,
                    {
                        "topic_metadata": {
                            "name": conn.topic,
                            "type": conn.msgtype,
                            "serialization_format": conn.ext.serialization_format or "cdr",
                            "offered_qos_profiles": _qos_v9(conn.ext.offered_qos_profiles),
                            "type_description_hash": conn.digest or _type_hash(conn.msgtype),
                        },
                        "message_count": 0,
                    },
                )
                entry["message_count"] += conn.msgcount
                n_file += conn.msgcount
            if n_file:
                first, last = reader.start_time, max(reader.end_time - 1, reader.start_time)
                start_ns = first if start_ns is None else min(start_ns, first)
                end_ns = last if end_ns is None else max(end_ns, last)
            else:
                first = last = 0
            total += n_file
            file_infos.append(
                {
                    "path": file.name,
                    "starting_time": {"nanoseconds_since_epoch": int(first)},
                    "duration": {"nanoseconds": int(last - first)},
                    "message_count": int(n_file),
                }
            )
        finally:
            reader.close()

    if dry_run:
        result.actions.append("write metadata.yaml")
        return result
    if not file_infos:
        result.readable = False
        return result
    custom = _old_custom_data(path)
    custom[REPAIRED_KEY] = "metadata.yaml rebuilt from the storage by ride-sim bag repair"
    metadata = {
        "rosbag2_bagfile_information": {
            "version": 9,
            "storage_identifier": storage,
            "relative_file_paths": [f["path"] for f in file_infos],
            "duration": {"nanoseconds": int((end_ns or 0) - (start_ns or 0))},
            "starting_time": {"nanoseconds_since_epoch": int(start_ns or 0)},
            "message_count": int(total),
            "topics_with_message_count": list(topics.values()),
            "compression_format": "",
            "compression_mode": "",
            "files": file_infos,
            "custom_data": custom,
            "ros_distro": "rosbags",
        }
    }
    _write_metadata(path, metadata)
    remove_reserve(path)
    result.actions.append("wrote metadata.yaml")
    result.repaired = True
    result.readable, result.counts = _opens(path)
    if not result.readable:
        result.problems.append("rosbags still does not open it")
    else:
        problem = _reads_fully(path, result.message_count)
        if problem:
            result.readable = False
            result.problems.append(problem)
    if listed is not None and listed > result.message_count:
        result.problems.append(
            f"{listed - result.message_count} of the {listed} messages the old metadata.yaml "
            "listed are lost"
        )
    return result


def _reads_fully(path: Path, count: int) -> str | None:
    """Why rosbags' reader does not read every message of the bag, in order (None: it does)."""
    from rosbags.rosbag2 import Reader

    try:
        with Reader(path) as reader:
            n, last = 0, None
            for _conn, timestamp, _data in reader.messages():
                if last is not None and timestamp < last:
                    return "rosbags reads its messages out of time order"
                n, last = n + 1, timestamp
    except Exception as exc:  # noqa: BLE001 - whatever rosbags raises, the bag is not readable
        return f"rosbags stops reading it: {one_line(exc) or type(exc).__name__}"
    if n != count:
        return f"rosbags reads {n} of its {count} messages"
    return None


def _listed_count(path: Path) -> int | None:
    """The message count of the bag's metadata.yaml as it was (None: none, or unreadable)."""
    import yaml

    try:
        info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        return int(info["message_count"])
    except Exception:  # noqa: BLE001 - no count to compare with
        return None


def _old_custom_data(path: Path) -> dict[str, str]:
    import yaml

    try:
        info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        return {str(k): str(v) for k, v in (info.get("custom_data") or {}).items()}
    except Exception:  # noqa: BLE001 - no old metadata: nothing to keep
        return {}


#: The largest tail written anew in place (from memory) when there is no room for a copy.
IN_PLACE_MAX = 64 << 20


def _free_name(path: Path) -> Path:
    if not path.exists():
        return path
    for k in range(1, 1000):
        candidate = path.with_name(f"{path.name}.{k}")
        if not candidate.exists():
            return candidate
    raise ConfigError("too many earlier copies kept aside", source=str(path))


def _repair_mcap_file(m, result: RepairResult, dry_run: bool) -> None:
    """Give one mapped MCAP file a complete summary, without its damaged bytes."""
    import errno
    import mmap

    from ride_sim.bagio.mcap_rebuild import Rebuilder, sound_prefix

    file, name = m.path, m.path.name
    result.problems.extend(describe_damage(m))
    result.damaged.extend((name, a, b) for a, b in m.damage)
    with open(file, "rb") as handle, mmap.mmap(handle.fileno(), 0, access=mmap.ACCESS_READ) as buf:
        keep, kept_records, schemas, channels = sound_prefix(m, buf)
        tail_only = all(a >= keep for a, _b in m.damage)
        if dry_run:
            result.actions.append(
                f"rewrite {name} from byte {keep} on with a complete index"
                + (f", leaving out {len(m.damage)} damaged byte range(s)" if m.damage else "")
            )
            return
        records = m.records[kept_records:]
        tmp = file.with_name(f".{name}.repair-tmp")
        try:
            with open(tmp, "wb") as out:
                out.write(buf[:keep])
                rebuilt = Rebuilder(m, buf, out, keep, kept_records, schemas, channels)
                rebuilt.add(records)
                rebuilt.finish()
                out.flush()
                os.fsync(out.fileno())
        except OSError as exc:
            tmp.unlink(missing_ok=True)
            if (
                exc.errno not in (errno.ENOSPC, errno.EDQUOT)
                or not tail_only
                or m.size - keep > IN_PLACE_MAX
            ):
                result.problems.append(
                    f"{name}: cannot be rewritten ({exc.strerror or exc}); left as it was"
                )
                return
            _in_place(m, buf, keep, kept_records, schemas, channels, result)
            return
        lost = bool(m.damage or rebuilt.orphans)
        _orphans(name, rebuilt, result)
        what = f"rewrote {name} from byte {keep} on with a complete index"
        if lost and tail_only:
            side = _keep_tail(file, buf, keep, m.size, result)
            what += f" (its old bytes {keep}-{m.size} are kept in {side.name})" if side else ""
    if lost and not tail_only:
        side = _free_name(file.with_name(f"{name}.damaged-original"))
        try:
            os.link(file, side)
        except OSError:
            os.replace(file, side)
        result.kept_aside.append(side)
        what += f" (the original is kept as {side.name})"
    os.replace(tmp, file)
    _fsync_dir(file.parent)
    result.actions.append(what)


def _orphans(name: str, rebuilt, result: RepairResult) -> None:
    for cid, n in sorted(rebuilt.orphans.items()):
        result.problems.append(
            f"{name}: {n} messages of channel {cid} left out (its channel or schema record "
            "was in the damaged bytes)"
        )


def _keep_tail(file: Path, buf, start: int, end: int, result: RepairResult) -> Path | None:
    """Keep bytes [start, end) of the file next to it (fsynced); None when there is no room."""
    side = _free_name(file.with_name(f"{file.name}.damaged-bytes-{start}-{end}"))
    try:
        with open(side, "wb") as handle:
            handle.write(buf[start:end])
            handle.flush()
            os.fsync(handle.fileno())
    except OSError as exc:
        side.unlink(missing_ok=True)
        result.problems.append(
            f"{file.name}: its old bytes {start}-{end} could not be kept ({exc.strerror or exc})"
        )
        return None
    result.kept_aside.append(side)
    return side


def _in_place(
    m, buf, keep: int, kept_records: int, schemas, channels, result: RepairResult
) -> None:
    """Repair without room for a copy (a full disk): rewrite only what follows the sound prefix.

    The prefix stays where it is; what follows it is written anew (from memory: at most
    IN_PLACE_MAX), after its old bytes were kept aside.
    """
    from io import BytesIO

    from ride_sim.bagio.mcap_rebuild import Rebuilder

    file, name = m.path, m.path.name
    out = BytesIO()
    rebuilt = Rebuilder(m, buf, out, keep, kept_records, schemas, channels)
    rebuilt.add(m.records[kept_records:])
    rebuilt.finish()
    _orphans(name, rebuilt, result)
    what = (
        f"wrote the end of {name} anew from byte {keep} on with a complete index "
        "(in place: no room for a copy)"
    )
    if m.damage or rebuilt.orphans:
        side = _keep_tail(file, buf, keep, m.size, result)
        what += f" (its old bytes {keep}-{m.size} are kept in {side.name})" if side else ""
    with open(file, "r+b") as handle:
        handle.truncate(keep)
        handle.seek(keep)
        handle.write(out.getvalue())
        handle.flush()
        os.fsync(handle.fileno())
    result.actions.append(what)


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _size(n: int) -> str:
    return (
        f"{n} bytes"
        if n < 10_000
        else f"{n / 1024:.0f} KiB"
        if n < 10_000_000
        else f"{n / 2**20:.0f} MiB"
    )


def _rebuilt(path: Path) -> bool:
    """Whether metadata.yaml was written by :func:`repair` (not by the bag's writer)."""
    import yaml

    try:
        info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        return REPAIRED_KEY in (info.get("custom_data") or {})
    except Exception:  # noqa: BLE001 - unreadable metadata: not ours
        return False


def _type_hash(msgtype: str) -> str:
    store = default_typestore()
    try:
        return store.hash_rihs01(msgtype) if msgtype in store.types else ""
    except Exception:  # noqa: BLE001 - a hash is optional in the metadata
        return ""


def _write_metadata(path: Path, metadata: dict) -> None:
    import yaml

    target = path / "metadata.yaml"
    tmp = path / "metadata.yaml.tmp"
    text = yaml.safe_dump(metadata, sort_keys=False, default_flow_style=False)
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, target)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise ConfigError(
            f"cannot write metadata.yaml ({exc.strerror or exc})", source=str(path)
        ) from None


def ensure_bag_readable(bag: str | os.PathLike) -> tuple[bool, str]:
    """For a run whose recorder died: make its bag open again. Returns (repaired, detail).

    ``repaired`` is True when the bag opens thanks to a repair: done now, or by the writer itself
    after a failed write (a full disk). ``detail`` is one line without the bag's path: exactly
    ``"finalised"`` for a bag its writer closed normally, else what was repaired, or why the bag
    cannot be made readable (then ``repaired`` is False). Never raises for a damaged or missing bag.
    """
    path = Path(bag)
    if not path.is_dir():
        return False, "no bag folder (the recorder did not create it)"
    opens, counts = _opens(path)
    if opens and not (path / RESERVE_NAME).exists():
        if not _rebuilt(path):
            return False, "finalised"
        return True, (
            f"readable, rebuilt from its storage when its writer stopped "
            f"({sum(counts.values())} messages on {len(counts)} topics)"
        )
    try:
        result = repair(path)
    except ConfigError as exc:
        return False, f"cannot be made readable: {one_line(exc)}"
    except Exception as exc:  # noqa: BLE001 - the run reports it in one line, whatever it is
        return False, f"cannot be made readable: {type(exc).__name__}: {one_line(exc)}"
    if result.was_readable:
        return False, "finalised"
    return result.readable, result.summary(verb=False)
