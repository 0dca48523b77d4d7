"""Per-bus, per-id and per-device counters: the data the hot path touches.

One :class:`IdStats` per (bus, arbitration id) serves both the frame view (one row
per id, cansniffer style) and the device table (a device's apis are its ids).
Everything is bounded: interval rings are fixed size and the number of ids per bus
is capped, so garbage traffic cannot grow memory without limit.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from canwatch.decode.can_id import FrcId
from canwatch.monitor.busload import BusLoadMeter

INTERVAL_RING = 128  # recent inter-frame intervals kept per id for the median period


class IdStats:
    """Counters of one arbitration id on one bus."""

    __slots__ = (
        "_pos",
        "arbitration_id",
        "changed",
        "device",
        "fields",
        "first_t",
        "frames",
        "intervals",
        "is_error",
        "is_extended",
        "is_fd",
        "last_data",
        "last_t",
        "prev_data",
    )

    def __init__(
        self,
        arbitration_id: int,
        is_extended: bool,
        fields: FrcId | None,
        device: DeviceState | None,
        t: float,
    ) -> None:
        self.arbitration_id = arbitration_id
        self.is_extended = is_extended
        self.is_error = False
        self.is_fd = False
        self.fields = fields
        self.device = device
        self.frames = 0
        self.first_t = t
        self.last_t = t
        self.last_data = b""
        self.prev_data = b""
        self.intervals: list[float] = []
        self._pos = 0
        self.changed = True  # dirty flag for the live frame view

    def add(self, t: float, data: bytes) -> None:
        """Hot path: one frame of this id."""
        if self.frames:
            dt = t - self.last_t
            if dt >= 0.0:
                iv = self.intervals
                if len(iv) < INTERVAL_RING:
                    iv.append(dt)
                else:
                    iv[self._pos] = dt
                    self._pos = (self._pos + 1) % INTERVAL_RING
                self.last_t = t
        else:
            self.first_t = self.last_t = t
        self.frames += 1
        if data != self.last_data:
            self.prev_data = self.last_data
            self.last_data = data
        self.changed = True

    def median_period(self) -> float | None:
        """Median of the recent inter-frame intervals, seconds (None below 2 frames)."""
        iv = self.intervals
        if not iv:
            return None
        s = sorted(iv)
        n = len(s)
        mid = n // 2
        return s[mid] if n % 2 else (s[mid - 1] + s[mid]) / 2.0

    def changed_bytes(self) -> list[int]:
        prev, cur = self.prev_data, self.last_data
        if len(prev) != len(cur):
            return list(range(len(cur)))
        return [i for i in range(len(cur)) if cur[i] != prev[i]]


class DeviceState:
    """One FRC device: (bus, device_type, manufacturer, device_number)."""

    __slots__ = (
        "apis",
        "bus",
        "device_number",
        "device_type",
        "dirty",
        "first_seen",
        "frames",
        "frames_at_window",
        "frames_per_s",
        "judged",
        "key",
        "last_seen",
        "longest_outage",
        "manufacturer",
        "online",
        "outages",
        "threshold",
    )

    def __init__(
        self, bus: str, device_type: int, manufacturer: int, device_number: int, threshold: float
    ) -> None:
        self.bus = bus
        self.device_type = device_type
        self.manufacturer = manufacturer
        self.device_number = device_number
        self.key = f"{bus}/{device_type}/{manufacturer}/{device_number}"
        self.apis: dict[int, IdStats] = {}
        self.frames = 0
        self.first_seen: float | None = None
        self.last_seen: float | None = None
        self.online = False
        self.outages = 0
        self.longest_outage = 0.0
        self.threshold = threshold  # offline after this long silent, seconds
        # judged only once a period is known: after one frame we cannot tell a
        # once-a-second device from a dead one
        self.judged = False
        self.frames_at_window = 0
        self.frames_per_s = 0.0
        self.dirty = True


@dataclass(slots=True)
class BusState:
    name: str
    load: BusLoadMeter
    frames: int = 0
    error_frames: int = 0
    first_t: float | None = None
    now: float = float("-inf")  # latest frame timestamp seen on this bus (log time)
    ids: dict[int, IdStats] = field(default_factory=dict)  # extended ids
    std_ids: dict[int, IdStats] = field(default_factory=dict)  # 11-bit ids
    ids_dropped: int = 0  # frames of new ids beyond the cap (counted, not kept)
    backwards: int = 0  # frames whose timestamp went back in time
    errors: dict[str, int] = field(
        default_factory=lambda: {"bus_error": 0, "bus_off": 0, "controller": 0, "other": 0}
    )
    state: str = "ok"
    last_scan: float = float("-inf")
    dirty: bool = True
