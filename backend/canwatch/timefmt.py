"""Log times for scripts: ISO 8601 UTC beside every epoch float, and ids as hex.

Log time is the frames' own clock: seconds since the Unix epoch for SocketCAN and most
recorded logs, but a log may also count from 0 (an ASC file, a hand-made test log).
Such a time is not a date, so it has no ISO form (null), rather than a 1970 date.
"""

from __future__ import annotations

import math
from datetime import UTC, datetime
from typing import Final

#: 2001-09-09 .. 2096-10-02: a log time in this range is taken as epoch time.
EPOCH_MIN: Final = 1e9
EPOCH_MAX: Final = 4e9


#: whole seconds formatted (a device's first seen, its last seen, ...), a few at a time
_seconds: dict[int, str] = {}


def iso_utc(t: float | None) -> str | None:
    """``1739380000.25`` -> ``"2025-02-12T17:06:40.250Z"``; None when ``t`` is not epoch time.

    The same text as ``datetime.fromtimestamp(t, UTC).isoformat(timespec="milliseconds")``
    (microseconds rounded half-even as datetime rounds them, then cut to milliseconds),
    with the date and time of each second formatted once: the live server writes a few
    hundred of these a second, most in the same second."""
    if t is None or not EPOCH_MIN < t < EPOCH_MAX:
        return None
    fraction, whole = math.modf(t)
    second = int(whole)
    micro = round(fraction * 1e6)
    if micro >= 1_000_000:
        second += 1
        micro -= 1_000_000
    text = _seconds.get(second)
    if text is None:
        if len(_seconds) >= 256:
            _seconds.clear()
        text = _seconds[second] = datetime.fromtimestamp(second, UTC).strftime("%Y-%m-%dT%H:%M:%S")
    return f"{text}.{micro // 1000:03d}Z"


def hex_id(arbitration_id: int, extended: bool = True) -> str:
    """29-bit ids as ``0x0205B841`` (8 digits), 11-bit as ``0x123``."""
    return f"0x{arbitration_id:08X}" if extended else f"0x{arbitration_id:03X}"
