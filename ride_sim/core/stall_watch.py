"""Times a process did not run: a periodic check that came much later than its period.

Free of any clock: the caller passes the monotonic time of each check.
"""

from __future__ import annotations


class StallWatch:
    """Notes every gap of ``report_s`` or more between two :meth:`check` calls.

    The first check only starts the watch (a slow start-up is no stall). A stall is placed in
    sim time after the newest stamp seen as of the check before it: what came in after the
    stall is taken before the check that finds it.

    Args:
        report_s: The shortest gap reported, s.
    """

    def __init__(self, report_s: float):
        self.report_s = report_s
        #: {"duration_s", "after_stamp_s"} for each stall found
        self.stalls: list[dict] = []
        self._alive_at: float | None = None
        self._stamp_at_check = 0

    def check(self, now: float, newest_stamp_ns: int) -> dict | None:
        """A check at monotonic time ``now`` (s), the newest stamp seen being ``newest_stamp_ns``.

        Returns:
            The stall found (also appended to :attr:`stalls`), or None.
        """
        if self._alive_at is None:
            self._alive_at, self._stamp_at_check = now, newest_stamp_ns
            return None
        gap, self._alive_at = now - self._alive_at, now
        before, self._stamp_at_check = self._stamp_at_check, newest_stamp_ns
        if gap < self.report_s:
            return None
        stall = {"duration_s": round(gap, 3), "after_stamp_s": round(before * 1e-9, 6)}
        self.stalls.append(stall)
        return stall
