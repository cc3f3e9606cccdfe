"""Messages received, written to a bag as their exact bytes and counted: the recorder's bag side.

Free of rclpy: :class:`Recording` makes one callback per topic (for a raw subscription) that
stamps and writes each message (:class:`ride_sim.bagio.BagWriter`).
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable

from ride_sim.bagio.writer import BagWriter

_STAMP_LE = struct.Struct("<iI")
_STAMP_BE = struct.Struct(">iI")


class Recording:
    """A bag being recorded: its topics, what each holds, the newest stamp seen.

    A message of a topic whose type begins with a stamp (``header``) is written at that stamp
    (a negative one at 0, counted in ``clamped_stamps``); any other at its receive time. After
    :meth:`stop` (the recorder closed, or failed) nothing more is written.

    Args:
        bag: The writer.
        receive_ns: The receive time now (the node clock), ns.
        on_error: Called with (exception, what was being done) when a write fails.
        last_rx: Filled with topic -> ``time.monotonic()`` of its latest message.
    """

    def __init__(
        self,
        bag: BagWriter,
        *,
        receive_ns: Callable[[], int],
        on_error: Callable[[BaseException, str], None],
        last_rx: dict[str, float],
    ):
        self.bag = bag
        self.counts: dict[str, int] = {}  # messages written per topic
        self.clamped_stamps = 0  # negative header stamps written at 0
        self.newest_stamp_ns = 0  # the newest header stamp written, ns
        self.open = True
        self._receive_ns = receive_ns
        self._on_error = on_error
        self._last_rx = last_rx

    def add_topic(
        self,
        topic: str,
        msgtype: str,
        qos,
        *,
        header: bool,
        watch: Callable[[bytes], None] | None = None,
    ) -> Callable[[bytes], None]:
        """Add ``topic`` to the bag; the callback that records one of its messages.

        Args:
            topic: The topic (resolved name).
            msgtype: Its full type (``pkg/msg/Type``).
            qos: Its rosbags QoS (stored in the bag's metadata).
            header: Whether its CDR bytes begin with a stamp (sec, nanosec at byte 4).
            watch: Also called with each message recorded (the run-end summaries).
        """
        self.bag.add_topic(topic, msgtype, qos=qos)
        self.counts[topic] = 0
        write, counts, last_rx = self.bag.write, self.counts, self._last_rx
        receive_ns = self._receive_ns

        def on_message(raw: bytes) -> None:
            if not self.open:
                return
            if header and len(raw) >= 12:
                sec, nsec = (_STAMP_LE if raw[1] == 1 else _STAMP_BE).unpack_from(raw, 4)
                stamp_ns = sec * 1_000_000_000 + nsec
                if stamp_ns < 0:
                    self.clamped_stamps += 1
                    stamp_ns = 0
                if stamp_ns > self.newest_stamp_ns:
                    self.newest_stamp_ns = stamp_ns
            else:
                stamp_ns = receive_ns()
            try:
                write(topic, msgtype, stamp_ns, raw)
            except Exception as exc:  # noqa: BLE001 - a disk error must stop the recording
                self._on_error(exc, f"writing {topic}")
                return
            counts[topic] += 1
            last_rx[topic] = time.monotonic()
            if watch is not None:
                watch(raw)

        return on_message

    def stop(self) -> None:
        """Write nothing more."""
        self.open = False

    def recorded(self, topic: str) -> int | None:
        """How many messages of ``topic`` are in the bag so far (None: not recorded)."""
        return self.counts.get(topic)

    @property
    def total(self) -> int:
        """Messages written, all topics."""
        return sum(self.counts.values())

    @property
    def finalised(self) -> bool:
        """Whether the bag was closed normally."""
        return self.bag.finalised

    @property
    def readable(self) -> bool:
        """Whether the bag opens (finalised, or rebuilt after a failed write)."""
        return self.finalised or bool(self.bag.readable)
