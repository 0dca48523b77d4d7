"""Per-bus, per-id and per-device counters: the data the hot path touches.

One :class:`IdStats` per (bus, arbitration id) serves both the frame view (one row
per id, cansniffer style) and the device table (a device's apis are its ids).
Everything is bounded: interval rings are fixed size and the number of ids per bus
is capped, so garbage traffic cannot grow memory without limit.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

from canwatch.decode.can_id import FrcId
from canwatch.monitor.busload import BusLoadMeter, Header8
from canwatch.monitor.controller import ControllerState

INTERVAL_RING = 128  # recent inter-frame intervals kept per id for the median period
RATE_WINDOWS = 5  # a device's frames/s: the mean of its last 5 one-second windows
SPECIAL_HEARTBEAT = 1
SPECIAL_BROADCAST = 2
SPECIAL_PENDING = 3
SPECIAL_INFO = 4  # the controller's system information packet (2027 proposal)


def _nothing_cached(data: bytes) -> int:
    """IdStats.bits_function until one is built (bits_length -1 keeps it uncalled)."""
    raise AssertionError("no bits_function yet")


class IdStats:
    """Counters of one arbitration id on one bus.

    ``Monitor.process`` updates them inline, with no method call per frame (a call
    would cost as much as the rest of the frame's work).
    """

    __slots__ = (
        "arbitration_id",
        "bits",
        "bits_data",
        "bits_dlc",
        "bits_function",
        "bits_length",
        "changed",
        "device",
        "direction",
        "expected_period",
        "fast_intervals",
        "fast_limit",
        "fields",
        "first_t",
        "frames",
        "gap_limit",
        "header8",
        "intervals",
        "is_error",
        "is_extended",
        "is_fd",
        "last_data",
        "last_t",
        "prev_data",
        "remote_frames",
        "short_intervals",
        "special",
        "target",
        "too_fast",
        "total_bits",
        "watch",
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
        # the device this id is evidence of (its own status / response frames), else None
        self.device = device
        # the device address the id belongs to, whichever way it goes (host commands too)
        self.target = device
        # who sends it (canwatch.decode.traffic: status, response, command, request,
        # broadcast, unknown; "standard" for 11-bit ids), decided once, at the first frame
        self.direction = "unknown"
        # the slow path the hot path hands it to: 0 none, SPECIAL_HEARTBEAT,
        # SPECIAL_BROADCAST, SPECIAL_PENDING (an unknown api not yet proven periodic)
        self.special = 0
        self.remote_frames = 0  # remote (RTR) frames: requests, whatever the api
        self.frames = 0
        self.first_t = t
        self.last_t = t
        self.last_data = b""
        self.prev_data = b""
        # the ring of recent intervals: a deque drops the oldest itself
        self.intervals: deque[float] = deque(maxlen=INTERVAL_RING)
        # How many of those intervals are short enough for two median checks, kept up
        # to date by the monitor as the ring turns, so the checks need no sort (see
        # median_side): 3 x interval <= short_limit (the monitor's offline_after), and
        # interval < fast_limit (TOO_FAST_RATIO x the spec period; -inf without one).
        self.short_intervals = 0
        self.fast_intervals = 0
        self.fast_limit = -math.inf
        self.changed = True  # dirty flag for the live frame view
        # Bus-load cache of the monitor's hot path, for plain frames (busload.py):
        # bits is the count of the frame (bits_data, DLC bits_dlc), -1: nothing cached;
        # bits_function(data) counts a payload of bits_length bytes (-1: none built).
        self.bits_function: Callable[[bytes], int] = _nothing_cached
        # what a 29-bit id's 8-byte payloads are counted from (busload.extended8_header)
        self.header8: Header8 | None = None
        # period checks against the frame spec (None / inf: no spec, no check)
        self.total_bits = 0  # every bit of this id on the wire so far (top talkers)
        self.expected_period: float | None = None
        self.gap_limit = float("inf")
        self.too_fast = False
        self.bits_length = -1
        self.bits_data = b""
        self.bits_dlc = -1
        self.bits = 0
        # the health engine's rules for this id (monitor/health.py), None: not watched
        self.watch: object | None = None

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


def median_side(n: int, below: int) -> bool | None:
    """Is the median of ``n`` values below a limit, when ``below`` of them are?

    "Below" must be monotone (every value below the limit sorts before every value
    that is not): then the median (the middle value, or the mean of the two middle
    ones) is below iff more than half are, and is not iff fewer than half are, or
    exactly half for odd ``n``. None: undecided (``n`` even, the two middle values on
    either side of the limit, or no values), take the median.

    For a mean of two middle values a and b: fl((a + b) / 2) lies between a and b in
    floating point too (both bounds are representable and rounding is monotone), so
    with both below a limit of the forms used here (3.0 * x <= c, x < c) so is the
    mean, and with neither below, neither is the mean.
    """
    mid = n >> 1
    if below > mid:
        return True
    if below < mid or n & 1:
        return False
    return None


class DeviceState:
    """One FRC device address: (bus, device_type, manufacturer, device_number).

    Presence rests on the frames the device sends itself (``first_seen`` is its first
    one): an address that only receives commands from the robot controller is
    ``unanswered``; one that only receives requests is not listed at all (a scan of
    device numbers is not a device). ``key`` never changes; the model and label are
    attributes that may improve as frames arrive.
    """

    __slots__ = (
        "apis",
        "bus",
        "command_apis",
        "device_number",
        "device_type",
        "dirty",
        "first_seen",
        "frames",
        "frames_at_window",
        "frames_per_s",
        "identity_key",
        "judged",
        "key",
        "label",
        "last_seen",
        "layout",
        "listed",
        "longest_outage",
        "manufacturer",
        "model",
        "online",
        "outage_end",
        "outages",
        "quiet_end",
        "rate_windows",
        "refresh_at",
        "status_apis",
        "threshold",
        "threshold_api",
        "unanswered",
    )

    def __init__(
        self, bus: str, device_type: int, manufacturer: int, device_number: int, threshold: float
    ) -> None:
        self.bus = bus
        self.device_type = device_type
        self.manufacturer = manufacturer
        self.device_number = device_number
        self.key = f"{bus}/{device_type}/{manufacturer}/{device_number}"
        self.apis: dict[int, IdStats] = {}  # every id of the address, either direction
        self.status_apis: list[IdStats] = []  # its periodic own frames: set the threshold
        self.command_apis: list[IdStats] = []  # the robot controller's commands to it
        self.listed = False  # in Monitor.devices: it sent frames, or it is commanded
        self.unanswered = False  # device_unanswered raised (commanded, never answered)
        self.outage_end: float | None = None  # when its latest outage ended
        self.quiet_end: float | None = None  # end of its latest short whole-device silence
        # identity, recomputed when its set of apis grows or a payload a model rule
        # reads changes (identity.refresh_identity, which keeps its inputs here)
        self.model: str | None = None
        self.layout: str | None = None
        self.label = ""
        self.identity_key: object = None
        self.frames = 0  # frames it sent itself
        self.first_seen: float | None = None
        self.last_seen: float | None = None
        self.online = False
        self.outages = 0
        self.longest_outage = 0.0
        self.threshold = threshold  # offline after this long silent, seconds
        # judged only once a period is known: after one frame we cannot tell a
        # once-a-second device from a dead one
        self.judged = False
        # the offline threshold is recomputed when frames reaches refresh_at (frames
        # 1..31, then every 32nd), starting with threshold_api, the id whose median
        # period set it last time (see Monitor._refresh_threshold)
        self.refresh_at = 1
        self.threshold_api: IdStats | None = None
        self.frames_at_window = 0
        # frames in each of the bus's last RATE_WINDOWS closed 1 s windows: their mean
        # is frames_per_s, steady for a steady device (one window flickers 156/157)
        self.rate_windows: deque[int] = deque(maxlen=RATE_WINDOWS)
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
    total_bits: int = 0  # bits of the kept ids, the denominator of their load shares
    ids_dropped: int = 0  # frames of new ids beyond the cap (counted, not kept)
    backwards: int = 0  # frames whose timestamp went back in time
    errors: dict[str, int] = field(
        default_factory=lambda: {"bus_error": 0, "bus_off": 0, "controller": 0, "other": 0}
    )
    state: str = "ok"
    # the controller's state from error frames (error-active ... bus-off), with since /
    # reason; ``state`` above is its coarse form (ok / warning / bus_off)
    controller: ControllerState = field(default_factory=ControllerState)
    last_scan: float = float("-inf")
    dirty: bool = True
    # Plain 8-byte frames with 29-bit ids whose bits are not counted yet: the monitor
    # counts them a list at a time (busload.extended8_bits) before the load window
    # closes and at the end of each Monitor.process call. Kept ids (their IdStats and
    # payloads), and ids over the cap (id and payload, counted into the load only).
    bulk_stats: list[IdStats] = field(default_factory=list)
    bulk_data: list[bytes] = field(default_factory=list)
    drop_ids: list[int] = field(default_factory=list)
    drop_data: list[bytes] = field(default_factory=list)
