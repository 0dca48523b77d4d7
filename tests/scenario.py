"""Hand-built FRC traffic for the monitor and analyze tests (no canwatch encoders)."""

from __future__ import annotations

import datetime as dt

from canwatch.frame import Frame

HEARTBEAT = 0x01011840


def heartbeat_payload(
    *,
    enabled: bool = False,
    autonomous: bool = False,
    test: bool = False,
    watchdog: bool | None = None,
    red: bool = True,
    match_number: int = 42,
    replay: int = 1,
    match_time: int = 255,
    tournament: int = 2,
    when: dt.datetime | None = None,
) -> bytes:
    """Bytes laid out by hand from the facts table (big-endian uint64 reading); the
    controller's clock reads ``when`` (default 2026-03-14 15:30:00 UTC)."""
    if watchdog is None:
        watchdog = enabled
    d4 = (
        int(red)
        | int(enabled) << 1
        | int(autonomous) << 2
        | int(test) << 3
        | int(watchdog) << 4
        | tournament << 5
    )
    d5 = (replay << 2) | (match_number >> 8)
    d6 = match_number & 0xFF
    # 2026-03-14 15:30:00: year 126 % 64 = 62, month 2 (0-based), day 14
    year, month, day, hour, minute, second = 62, 2, 14, 15, 30, 0
    if when is not None:
        year, month, day = (when.year - 1900) % 64, when.month - 1, when.day
        hour, minute, second = when.hour, when.minute, when.second
    d3 = year | (month & 0b11) << 6
    d2 = (month >> 2) | day << 2 | (second & 1) << 7
    d1 = (second >> 1) | (minute & 0b111) << 5
    d0 = (minute >> 3) | hour << 3
    return bytes([d0, d1, d2, d3, d4, d5, d6, match_time])


def frc_id(device_type: int, manufacturer: int, api_id: int, device_number: int) -> int:
    return device_type << 24 | manufacturer << 16 | api_id << 6 | device_number


def periodic(
    arb: int, start: float, stop: float, period: float, data: bytes = bytes(8), bus: str = "can0"
) -> list[Frame]:
    """Frames every ``period`` from ``start`` while t < ``stop`` (integer steps, no drift)."""
    n = 0
    out: list[Frame] = []
    while True:
        t = round(start + n * period, 9)
        if t >= stop - 1e-12:
            return out
        out.append(Frame(t, bus, arb, data))
        n += 1


def merged(*streams: list[Frame]) -> list[Frame]:
    return sorted((f for s in streams for f in s), key=lambda f: f.timestamp)
