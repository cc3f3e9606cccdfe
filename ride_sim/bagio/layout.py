"""What a rosbag2 bag folder holds: storages and their file suffixes, the writer's disk reserve."""

from __future__ import annotations

from pathlib import Path

STORAGES = ("mcap", "sqlite3")
STORAGE_SUFFIX = {".mcap": "mcap", ".db3": "sqlite3"}
#: A file of free space kept in the bag folder while it is written, freed to finish the bag
#: (truncate a torn tail, write the footer and metadata.yaml) when the disk fills up.
RESERVE_NAME = ".ride_sim_reserve"


def remove_reserve(folder: Path) -> bool:
    """Free the bag's disk reserve; True when there was one."""
    try:
        (Path(folder) / RESERVE_NAME).unlink()
        return True
    except FileNotFoundError:
        return False


#: The metadata.yaml ``custom_data`` key under which the recorder lists the times it did not run
#: (a JSON list of {"duration_s", "after_stamp_s"}); ``ride-sim analyse`` reports them.
RECORDER_STALLS_KEY = "ride_sim.recorder.stalls"
#: The metadata.yaml ``custom_data`` key holding the recorder's namespace (``/`` for the root):
#: the bag's topics are named relative to it (ride_sim.wire.topics.bag_name).
NAMESPACE_KEY = "ride_sim.namespace"
