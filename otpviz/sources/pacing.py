"""Real-time pacing of recorded frames: a recording played as a camera."""

from __future__ import annotations

import time


class Pacer:
    """Holds each item back until as much wall time has passed since the first one as its stamp
    says (s): a recording comes no faster than it was recorded. Late items go at once."""

    def __init__(self) -> None:
        self._first: tuple[float, float] | None = None  # (wall time, stamp) of the first item, s

    def wait(self, stamp_s: float) -> None:
        now = time.perf_counter()
        if self._first is None:
            self._first = (now, stamp_s)
            return
        wait = (stamp_s - self._first[1]) - (now - self._first[0])
        if wait > 0:
            time.sleep(wait)
