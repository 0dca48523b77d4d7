"""The monitor: frames in, state and events out, judged only on frame timestamps.

``process(frames)`` is the hot path: per frame a dict lookup and a few counter
updates. Time-based judgments (a device silent too long, the heartbeat gone) are
made two ways that give identical answers: when the late frame finally arrives
(the gap is measured between two timestamps) and in ``advance(bus, now)`` for
silences still going on. Both stamp the event at ``last frame + threshold``, so a
replay at 1x, 10x or full speed yields the same events whatever the batch sizes.
The end of a replayed log is not an outage: nothing advances a bus past its last
frame except a later frame on that bus (or the live server's clock for a live bus).

Presence rests on the frames a device sends itself. Each new arbitration id gets a
direction once (``shared/frc/traffic.json``, :mod:`canwatch.decode.traffic`): a status
or response frame is evidence of its device; a command from the robot controller makes
the address a device that is ``unanswered`` until it answers (``device_unanswered``
after a few seconds); a request alone (a probe, a parameter read) makes nothing; an api
whose direction is not public counts once it is periodic. Offline thresholds come only
from periodic status frames.

Why one long module: ``process`` inlines the common case of every per-frame step (a method
call per frame would cost as much as the frame's work), so the slow paths it hands
off to live beside it in the same class; splitting them out would put the two halves
of one rule in two files. The heartbeat (:mod:`canwatch.monitor.heartbeat`) and the
naming of devices (:mod:`canwatch.monitor.identity`) are their own modules.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from canwatch.decode.can_id import FrcId, decode_id, is_nonconforming
from canwatch.decode.decoders import Decoders
from canwatch.decode.errors import decode_error_frame
from canwatch.decode.heartbeat import HEARTBEAT_ID
from canwatch.decode.model import ModelTables, load_model_tables
from canwatch.decode.signals import FrameSpecRegistry, load_frame_specs
from canwatch.decode.traffic import OWN, TrafficTable, load_traffic
from canwatch.frame import Frame
from canwatch.monitor.busload import (
    BusLoadMeter,
    Header8,
    LoadWindow,
    extended8_bits,
    extended8_header,
    extended8_total,
    frame_bits,
    payload8_bits,
    plain_bits,
    plain_bits_function,
    uses_bulk,
)
from canwatch.monitor.controller import BUS_STATE, MEANING
from canwatch.monitor.events import (
    ActiveAlarms,
    Alarm,
    DeviceRef,
    Event,
    EventLog,
    MatchContext,
    Severity,
)
from canwatch.monitor.health import HealthWatch
from canwatch.monitor.heartbeat import DUPLICATE_PERIOD, HeartbeatWatch
from canwatch.monitor.identity import label, refresh_identity, what
from canwatch.monitor.match import MAX_SAMPLES, BusMatch, SampleBudget
from canwatch.monitor.matches import MatchLog
from canwatch.monitor.state import (
    INTERVAL_RING,
    RATE_WINDOWS,
    SPECIAL_BROADCAST,
    SPECIAL_HEARTBEAT,
    SPECIAL_INFO,
    SPECIAL_PENDING,
    BusState,
    DeviceState,
    IdStats,
    median_side,
)
from canwatch.spec import SpecTables

if TYPE_CHECKING:
    from canwatch.decode.dbc import DbcDecoder
    from canwatch.monitor.roster import Roster, RosterEntry

MISSING_AFTER = 2.0  # roster devices must be heard within 2 s of traffic starting
UNANSWERED_AFTER = 3.0  # commanded this long with no frame back: device_unanswered
SCAN_INTERVAL = 0.010  # advance() scans a bus at most every 10 ms of log time
THRESHOLD_REFRESH = 32  # recompute a device's offline threshold every N of its frames
GAP_PERIODS = 5.0  # frame_gaps: an id silent for more than 5 of its spec periods
TOO_FAST_RATIO = 0.6  # frame_too_fast: median period under 60 % of the spec's
PAIR_MERGE = 0.1  # frame_too_fast: frames closer than 10 % of the period are one send
PROMOTE_INTERVALS = 4  # an unknown api is periodic after at least this many intervals,
PROMOTE_SPAN = 1.0  # seen over at least this long (s), a burst is not periodic,
PROMOTE_SPREAD = 3.0  # with no recent interval over 3 x their median


@dataclass(slots=True)
class MonitorSettings:
    offline_after: float = 0.5
    bus_load_threshold: float = 0.80
    nominal_bitrate: int = 1_000_000
    data_bitrate: int | None = None
    bitrates: dict[str, tuple[int, int | None]] = field(default_factory=dict)
    max_ids_per_bus: int = 4096
    max_devices: int = 4096
    keep_heartbeat_samples: bool = True
    #: heartbeat change points kept, all buses together (None: every one); the rest
    #: are counted in ``Monitor.heartbeat_samples_dropped``
    max_heartbeat_samples: int | None = MAX_SAMPLES
    #: battery voltage (PDH / PDP) under which a brownout is a warning, and critical
    brownout_warning: float = 7.0
    brownout_critical: float = 6.3


def _count_bits(load: BusLoadMeter, frame: Frame) -> int:
    """BusLoadMeter.add's sums for a frame without a usable IdStats cache; returns
    its bits (both phases) for the top-talker shares.

    A plain frame (busload.py) is counted directly: these are the ids over the cap,
    where a bus of random ids would only churn frame_bits' memo. Anything else goes
    through the exact, memoised frame_bits.
    """
    payload = frame.data
    if len(payload) == frame.dlc <= 8 and not (frame.is_fd or frame.is_remote or frame.is_error):
        bits = plain_bits(frame.arbitration_id, frame.is_extended, payload)
        load.nominal_bits += bits
        load.frames += 1
        return bits
    nominal, data = frame_bits(frame)
    if nominal or data:
        load.nominal_bits += nominal
        load.data_bits += data
        load.frames += 1
    return nominal + data


def _plain_bits(stats: IdStats, frame: Frame) -> int:
    """Bits of a Classical data frame the id's bits_function does not fit.

    A plain frame of a new payload length gets a new bits_function for that length
    (then cached with its count); anything else (a DLC that is not the payload length,
    more than 8 bytes) is counted by frame_bits.
    """
    data = frame.data
    n = len(data)
    if frame.dlc != n or n > 8:
        return frame_bits(frame)[0]
    stats.bits_function = plain_bits_function(frame.arbitration_id, frame.is_extended, n)
    stats.bits_length = stats.bits_dlc = n
    stats.bits_data = data
    stats.bits = stats.bits_function(data)
    return stats.bits


def _flush_bits(bus: BusState) -> None:
    """Count the frames the hot path left in ``bus``'s bulk lists (see Monitor.process).

    Into the open load window, the bus's and each kept id's total (top talkers), and
    the id's cache (the last payload of an id wins, as it would frame by frame).
    """
    load = bus.load
    if bus.drop_ids:
        load.nominal_bits += extended8_total(bus.drop_ids, bus.drop_data)
        bus.drop_ids.clear()
        bus.drop_data.clear()
    kept = bus.bulk_stats
    if kept:
        payloads = bus.bulk_data
        if uses_bulk(len(kept)):
            counts = extended8_bits([s.arbitration_id for s in kept], payloads)
        else:
            # in one loop, each with its id's header counted once (the id's header8):
            # half the work of a whole frame's count
            heads: list[Header8] = []
            append = heads.append
            for stats in kept:
                head = stats.header8
                if head is None:
                    head = stats.header8 = extended8_header(stats.arbitration_id)
                append(head)
            counts = payload8_bits(heads, payloads)
        total = sum(counts)
        load.nominal_bits += total
        bus.total_bits += total
        for stats, data, bits in zip(kept, payloads, counts, strict=True):
            stats.total_bits += bits
            stats.bits = bits
            stats.bits_data = data
            stats.bits_dlc = 8
        kept.clear()
        payloads.clear()


class Monitor:
    """All live state of every bus; no I/O."""

    def __init__(
        self,
        spec: SpecTables,
        settings: MonitorSettings | None = None,
        roster: Roster | None = None,
        frame_specs: FrameSpecRegistry | None = None,
        event_history: int | None = None,
        traffic: TrafficTable | None = None,
        models: ModelTables | None = None,
    ) -> None:
        """``event_history``: the most events kept (the oldest go first, counted in
        ``events.dropped``); None keeps every event (analyze, export)."""
        self.spec = spec
        self.settings = settings or MonitorSettings()
        self.roster = roster
        # payload layouts and spec periods; the built-in specs unless given
        self.frame_specs = frame_specs if frame_specs is not None else load_frame_specs()
        self.traffic = traffic if traffic is not None else load_traffic()
        self.models = models if models is not None else load_model_tables()
        self.dbc: DbcDecoder | None = None  # --dbc: decodes before the frame specs
        self._decoders: tuple[DbcDecoder | None, FrameSpecRegistry, Decoders] | None = None
        self.buses: dict[str, BusState] = {}
        # every device address seen; ``devices`` holds the listed ones: they sent frames
        # of their own, or the robot controller commands them
        self.addresses: dict[str, DeviceState] = {}
        self.devices: dict[str, DeviceState] = {}
        self.events = EventLog(event_history)
        self.alarms = ActiveAlarms()
        self.frames = 0
        self.error_frames = 0
        self.start: float | None = None
        self.end: float | None = None
        self.devices_dropped = 0
        self.sample_budget = SampleBudget(self.settings.max_heartbeat_samples)
        self.heartbeats = HeartbeatWatch(
            spec.heartbeat_layouts[0],
            self._emit,
            self.alarms,
            self.settings.keep_heartbeat_samples,
            self.sample_budget,
            spec,
        )
        self.matches: dict[str, BusMatch] = self.heartbeats.matches
        self.match_log = MatchLog()  # matches cut from the heartbeat (match reports)
        self.health = HealthWatch(self)  # faults, brownouts, resets from payloads
        self._info_packet = spec.info_packets[0] if spec.info_packets else None
        self._nonconforming_seen: set[tuple[str, int]] = set()
        self._quirks_noted: set[tuple[int, int]] = set()
        self._roster_checked: set[str] = set()
        self._unexpected_seen: set[str] = set()
        self._roster_buses = roster.buses() if roster else set()
        # IdStats.short_intervals counts intervals with 3 x interval <= this
        self._short_limit = self.settings.offline_after

    @property
    def heartbeat_samples_dropped(self) -> int:
        """Heartbeat change points not kept (over ``max_heartbeat_samples``)."""
        return self.sample_budget.dropped

    # ------------------------------------------------------------------ hot path
    def process(self, frames: Sequence[Frame]) -> None:
        """Per frame, in order: the bus's clock, its load windows, error frames, the
        id's counters and bits on the wire, the device's silence check, heartbeats.

        The common case is handled inline, without method calls (each would cost as
        much as the rest of the frame): a frame inside the open load window, of a known
        id whose bit count is cached or cheap (see busload's plain frames), from an
        online device that breaks no silence. Anything else goes to the methods that
        hold the full logic (_device_frame, _count_bits, _plain_bits, ...).

        Bulk bit counting: a plain frame with a 29-bit id and 8 data bytes whose count
        the id's cache does not hold (most new payloads, every frame of an id over the
        cap) is only counted as a frame here; its bits are counted with the others of
        its bus in one busload.extended8_bits call (_flush_bits), before the bus's load
        window closes and when this call ends. So every sum is exact at both points,
        the only ones where anything reads them.
        """
        buses = self.buses
        cap = self.settings.max_ids_per_bus
        short_limit = self._short_limit
        for frame in frames:
            bus = buses.get(frame.bus)
            t = frame.timestamp
            if bus is None:
                bus = self._new_bus(frame.bus)
                bus.first_t = t  # a bus is created by its first frame
            if t < bus.now:
                bus.backwards += 1
            else:
                bus.now = t
            bus.frames += 1
            load = bus.load
            if not t < load.window_end:  # BusLoadMeter.add's roll, only when it can close
                if bus.bulk_stats or bus.drop_ids:
                    _flush_bits(bus)  # the frames of the window that may close
                closed = load.advance(t)
                if closed:
                    self._windows_closed(bus, closed)
            if frame.is_error:
                self._error_frame(bus, frame)  # no bits on the wire (see busload)
                continue
            if bus.state == "bus_off":
                # traffic again after bus-off: the controller recovered
                self._bus_recovered(bus, t)
            arb = frame.arbitration_id
            ids = bus.ids if frame.is_extended else bus.std_ids
            stats = ids.get(arb)
            if stats is None:
                # _new_id's cap check first, inline: a bus of random ids lands here
                if len(bus.ids) + len(bus.std_ids) < cap:
                    stats = self._new_id(bus, frame, ids)
                else:
                    bus.ids_dropped += 1
                if stats is None:  # not kept, but it was on the wire
                    data = frame.data
                    if (
                        frame.dlc == 8
                        and len(data) == 8
                        and frame.is_extended
                        and not (frame.is_fd or frame.is_remote)
                    ):
                        bus.drop_ids.append(arb)  # bulk: counted by _flush_bits
                        bus.drop_data.append(data)
                        load.frames += 1
                    else:
                        _count_bits(load, frame)
                    continue
            data = frame.data
            health = False  # a watched payload (monitor/health.py) changed

            # Bits on the wire (BusLoadMeter.add's sums). A plain frame (busload.py)
            # repeating the id's last counted payload reuses its count; a new 8-byte
            # payload of a 29-bit id is left for the bulk count (see above); another
            # plain payload of the usual length costs one call of the id's bits_function.
            remote = False
            if frame.is_fd or frame.is_remote:
                remote = frame.is_remote
                if remote:  # a request, whatever its api: never evidence of a device
                    stats.remote_frames += 1
                bits = _count_bits(load, frame)
                stats.total_bits += bits  # this id's share of the bus (top talkers)
                bus.total_bits += bits
            else:
                dlc = frame.dlc
                if data == stats.bits_data and dlc == stats.bits_dlc:
                    bits = stats.bits
                elif dlc == 8 and len(data) == 8 and frame.is_extended:
                    bus.bulk_stats.append(stats)  # counted by _flush_bits
                    bus.bulk_data.append(data)
                    bits = 0
                elif dlc == stats.bits_length == len(data):
                    bits = stats.bits_function(data)
                    stats.bits = bits
                    stats.bits_data = data
                    stats.bits_dlc = dlc
                else:
                    bits = _plain_bits(stats, frame)
                if bits:
                    load.nominal_bits += bits
                    stats.total_bits += bits  # this id's share of the bus (top talkers)
                    bus.total_bits += bits
                load.frames += 1

            # the id's counters (IdStats), inline
            if stats.frames:
                dt = t - stats.last_t
                if dt >= 0.0:
                    # the ring, and its counts of short intervals (see IdStats)
                    intervals = stats.intervals
                    if len(intervals) == INTERVAL_RING:  # the append drops the oldest
                        old = intervals[0]
                        if 3.0 * old <= short_limit:
                            stats.short_intervals -= 1
                        if old < stats.fast_limit:
                            stats.fast_intervals -= 1
                    intervals.append(dt)
                    if 3.0 * dt <= short_limit:
                        stats.short_intervals += 1
                    if dt < stats.fast_limit:
                        stats.fast_intervals += 1
                    stats.last_t = t
                    if dt > stats.gap_limit:  # inf unless the spec gives a period
                        self._frame_gap(bus, stats, t, dt)
            else:
                stats.first_t = stats.last_t = t
                stats.last_data = stats.prev_data = data  # the baseline payload
                health = stats.watch is not None
            stats.frames += 1
            if data != stats.last_data:
                stats.prev_data = stats.last_data
                stats.last_data = data
                health = stats.watch is not None
            stats.changed = True

            device = stats.device  # set only for the device's own frames (evidence)
            if device is not None and not remote:
                # Fast path of _device_frame: online, and this frame ends no silence
                # longer than the threshold, so there is nothing to report; count it.
                last = device.last_seen
                if (
                    device.online
                    and last is not None
                    and not (t - last > device.threshold and device.judged)
                ):
                    if t >= last:
                        device.last_seen = t
                    n = device.frames + 1
                    device.frames = n
                    device.dirty = True
                    if n == device.refresh_at:
                        self._refresh_threshold(device)
                else:
                    self._device_frame(device, t)
            elif stats.special:
                special = stats.special
                if special == SPECIAL_HEARTBEAT:
                    if not remote:
                        self.heartbeats.frame(bus, t, data, frame.is_fd)
                        hb = self.matches[bus.name].latest
                        if hb is not None:
                            self.match_log.heartbeat(bus.name, t, hb)
                elif special == SPECIAL_INFO:
                    if not remote:
                        self.heartbeats.info_frame(bus, t, arb, data)
                elif special == SPECIAL_BROADCAST:
                    self._broadcast(bus, frame)  # type 0, manufacturer 0
                elif not remote:
                    # SPECIAL_PENDING: an unknown api, not yet periodic; looked at on its
                    # frames 2, 4, 8, .. 128, then every 128th (a median is a sort): the
                    # same frames give the same answer whatever the batches
                    n = stats.frames
                    if not n & (n - 1) or not n & 127:
                        self._pending(stats)
            if health and not remote:
                self.health.frame(stats, t, data)
        for bus in buses.values():
            if bus.bulk_stats or bus.drop_ids:
                _flush_bits(bus)
        self.frames += len(frames)

    def _device_frame(self, device: DeviceState, t: float) -> None:
        """A frame of ``device`` at ``t``: first heard, back online, or just counted."""
        last = device.last_seen
        if last is None:
            device.first_seen = t
            device.online = True
            self._first_evidence(device, t)
        else:
            gap = t - last
            if gap > device.threshold and device.judged:
                if device.online:
                    self._device_offline(device, last)
                self._device_online(device, t, gap)
            elif not device.online:
                self._device_online(device, t, gap)
        if last is None or t >= last:
            device.last_seen = t
        device.frames += 1
        device.dirty = True
        if device.frames == device.refresh_at:
            self._refresh_threshold(device)

    # ------------------------------------------------------------------ creation
    def _new_bus(self, name: str) -> BusState:
        nominal, data = self.settings.bitrates.get(
            name, (self.settings.nominal_bitrate, self.settings.data_bitrate)
        )
        bus = BusState(name=name, load=BusLoadMeter(nominal, data))
        self.buses[name] = bus
        return bus

    def _new_id(self, bus: BusState, frame: Frame, ids: dict[int, IdStats]) -> IdStats | None:
        """A new arbitration id: its fields, its direction (once: cached in the IdStats,
        never looked up per frame), its device address and the slow path it needs."""
        if len(bus.ids) + len(bus.std_ids) >= self.settings.max_ids_per_bus:
            bus.ids_dropped += 1
            return None
        arb = frame.arbitration_id
        fields: FrcId | None = decode_id(arb) if frame.is_extended else None
        address: DeviceState | None = None
        direction = "standard"
        special = 0
        if fields is not None:
            if fields.device_type == 0:
                direction = "broadcast"  # global (manufacturer 0) or a vendor's own
                if fields.manufacturer == 0:
                    special = SPECIAL_BROADCAST
            else:
                direction = self.traffic.direction(
                    fields.device_type, fields.manufacturer, fields.api_id
                )
                if direction == "unknown":
                    # a frame spec (built in or --spec-dir) describes a device's own frame
                    found = self.frame_specs.candidates(
                        fields.device_type, fields.manufacturer, fields.api_id
                    )
                    if found:
                        direction = "status" if any(f.periodic for f in found) else "response"
                if direction != "broadcast":  # the robot controller's frames address no one
                    address = self._address_for(bus.name, fields)
                    if address is None:
                        bus.ids_dropped += 1
                        return None
            if arb == HEARTBEAT_ID:
                special = SPECIAL_HEARTBEAT
            elif self._info_packet is not None and self._info_packet.matches(arb):
                special = SPECIAL_INFO  # the controller's information packet (2027)
            if is_nonconforming(fields, self.spec):
                self._nonconforming(bus.name, frame, fields)
        stats = IdStats(arb, frame.is_extended, fields, None, frame.timestamp)
        stats.is_fd = frame.is_fd
        stats.direction = direction
        stats.special = special
        if special == SPECIAL_HEARTBEAT:
            # the hot path counts its intervals under this (two heartbeat sources?)
            stats.fast_limit = DUPLICATE_PERIOD
        ids[arb] = stats
        if address is not None and fields is not None:
            stats.target = address
            address.apis[fields.api_id] = stats
            if direction in OWN:
                stats.device = address
                stats.watch = self.health.watch_for(
                    fields.device_type, fields.manufacturer, fields.api_id
                )
                if direction == "status":
                    self._status_api(address, stats)
            elif direction == "command":
                address.command_apis.append(stats)
                if not address.listed:
                    self._list(address, frame.timestamp)
            elif direction == "unknown":
                stats.special = SPECIAL_PENDING
        return stats

    def _address_for(self, bus: str, f: FrcId) -> DeviceState | None:
        key = f"{bus}/{f.device_type}/{f.manufacturer}/{f.device_number}"
        device = self.addresses.get(key)
        if device is None:
            if len(self.addresses) >= self.settings.max_devices:
                self.devices_dropped += 1
                return None
            device = DeviceState(
                bus, f.device_type, f.manufacturer, f.device_number, self.settings.offline_after
            )
            self.addresses[key] = device
        return device

    def _status_api(self, device: DeviceState, stats: IdStats) -> None:
        """A periodic frame of the device's own: it sets the offline threshold, and the
        frame spec's period (when known) arms frame_gaps and frame_too_fast."""
        device.status_apis.append(stats)
        f = stats.fields
        if f is None:
            return
        period = self.frame_specs.period_range_ms(f.device_type, f.manufacturer, f.api_id)
        if period is not None:
            stats.expected_period = period[0] / 1000.0
            stats.fast_limit = TOO_FAST_RATIO * stats.expected_period
            stats.gap_limit = GAP_PERIODS * period[1] / 1000.0

    def _list(self, device: DeviceState, t: float) -> None:
        """The address becomes a device: it sent a frame of its own, or it is commanded."""
        device.listed = True
        device.dirty = True
        self.devices[device.key] = device
        pair = (device.device_type, device.manufacturer)
        quirk = self.models.quirk(*pair)
        if quirk is not None and pair not in self._quirks_noted:
            self._quirks_noted.add(pair)
            ref = self.device_ref(device)
            self._emit(
                t,
                device.bus,
                "id_quirk",
                "info",
                f"{quirk.note} (first: {ref.label})",
                ref,
                device_type=device.device_type,
                manufacturer=device.manufacturer,
            )

    # ------------------------------------------------------------------ unknown apis
    def _pending(self, stats: IdStats) -> None:
        """A frame of an api whose direction is not public: it becomes its device's own
        traffic once periodic (PROMOTE_*), if the robot controller sends that address no
        known command. Called on fixed frames of the api (see process), so the answer
        does not depend on how the frames were batched."""
        device = stats.target
        if device is None or device.command_apis:
            return
        intervals = stats.intervals
        if len(intervals) < PROMOTE_INTERVALS or stats.last_t - stats.first_t < PROMOTE_SPAN:
            return
        period = stats.median_period()
        if not period or max(intervals) > PROMOTE_SPREAD * period:
            return
        stats.special = 0
        stats.device = device
        self._status_api(device, stats)
        device.frames += stats.frames - stats.remote_frames
        device.refresh_at = device.frames + 1
        device.dirty = True
        if device.first_seen is None:
            # heard since this id's first frame: the same whatever the batch sizes
            device.first_seen = stats.first_t
            device.last_seen = stats.last_t
            device.online = True
            self._first_evidence(device, stats.first_t)
        elif device.last_seen is None or stats.last_t > device.last_seen:
            device.last_seen = stats.last_t

    # ------------------------------------------------------------------ thresholds
    def _refresh_threshold(self, device: DeviceState) -> None:
        """threshold = max(offline_after, 3 x the shortest median period of its status ids).

        Only the device's periodic status frames count: responses and the robot
        controller's commands come and go. Runs at the device's frames 1..31 and then
        every THRESHOLD_REFRESH-th. Each median is a sort, so the id that set the
        threshold last time is tried first: if 3 x its period is within offline_after,
        the max is offline_after whatever the other ids' periods are, and they need no
        sort. Nor does that id, mostly: its count of short intervals decides (median_side).
        """
        n = device.frames
        self._check_too_fast(device)
        device.refresh_at = (
            n + 1 if n < THRESHOLD_REFRESH - 1 else (n // THRESHOLD_REFRESH + 1) * THRESHOLD_REFRESH
        )
        floor = self.settings.offline_after
        first = device.threshold_api
        if first is not None:
            short = (
                median_side(len(first.intervals), first.short_intervals)
                if floor == self._short_limit
                else None
            )
            if short is None:
                p = first.median_period()
                short = p is not None and 3.0 * p <= floor
            if short:
                device.judged = True
                device.threshold = floor
                return
        best: IdStats | None = None
        shortest = 0.0
        for stats in device.status_apis:
            p = stats.median_period()
            if p is not None and (best is None or p < shortest):
                best, shortest = stats, p
        if best is not None:
            device.threshold_api = best
            device.judged = True
            device.threshold = max(floor, 3.0 * shortest)

    def _check_too_fast(self, device: DeviceState) -> None:
        """frame_too_fast: an id's period well under its spec period, the sign of two
        devices answering to one id (a duplicate device number).

        Frames closer than PAIR_MERGE of the period count as one send (some senders
        send a frame twice, a few ms apart), and the median absorbs jitter."""
        for stats in device.status_apis:
            expected = stats.expected_period
            if expected is None or stats.too_fast or len(stats.intervals) < 16:
                continue
            # the count of fast intervals decides without a sort, unless undecided:
            # merging pairs only makes intervals longer, so "not fast" stays so
            if stats.fast_limit == TOO_FAST_RATIO * expected and (
                median_side(len(stats.intervals), stats.fast_intervals) is False
            ):
                continue
            period = _merged_median(stats, PAIR_MERGE * expected)
            if period is not None and period < TOO_FAST_RATIO * expected:
                stats.too_fast = True
                ref = self.device_ref(device)
                api = stats.fields.api_id if stats.fields else 0
                self._emit(
                    stats.last_t,
                    device.bus,
                    "frame_too_fast",
                    "warning",
                    f"{ref.label} api 0x{api:03X} every {period * 1000:.1f} ms, "
                    f"default {expected * 1000:.0f} ms: two devices with this number, "
                    "or a faster period set in robot code?",
                    ref,
                    api_id=api,
                    period_ms=round(period * 1000.0, 3),
                    expected_ms=round(expected * 1000.0, 3),
                )

    def _frame_gap(self, bus: BusState, stats: IdStats, t: float, gap: float) -> None:
        """frame_gaps: one id silent for more than GAP_PERIODS periods.

        One incident, one story: a gap that ends with, or overlaps, an outage of the
        whole device is told by device_offline / device_online; "while the device kept
        talking" only when another frame of the device arrived inside the gap; a short
        silence of the whole device (under its offline threshold) is told once."""
        device = stats.device
        if device is None or device.last_seen is None:
            return
        t0 = t - gap
        if device.judged and t - device.last_seen > device.threshold:
            return  # this frame ends an outage of the device: device_online says it
        if device.outage_end is not None and device.outage_end > t0:
            return  # the gap overlaps the device's outage: folded into it
        if device.quiet_end is not None and device.quiet_end > t0:
            return  # the same whole-device silence, told already
        ref = self.device_ref(device)
        api = stats.fields.api_id if stats.fields else 0
        if device.last_seen > t0:
            self._emit(
                t,
                bus.name,
                "frame_gaps",
                "warning",
                f"{ref.label} api 0x{api:03X} missing for {gap * 1000:.0f} ms "
                "while the device kept talking",
                ref,
                fold_key=f"frame_gaps:{device.key}:{api}",
                api_id=api,
                gap_ms=round(gap * 1000.0, 1),
                whole_device=False,
            )
            return
        silent = t - device.last_seen
        device.quiet_end = t
        self._emit(
            t,
            bus.name,
            "frame_gaps",
            "warning",
            f"{ref.label} sent nothing for {silent * 1000:.0f} ms (under its "
            f"{device.threshold * 1000:.0f} ms offline threshold): frames dropped on the bus?",
            ref,
            fold_key=f"frame_gaps:{device.key}:quiet",
            api_id=api,
            gap_ms=round(silent * 1000.0, 1),
            whole_device=True,
        )

    # ------------------------------------------------------------------ time
    def advance(self, bus_name: str, now: float | None = None) -> None:
        """Judge silences on ``bus_name`` up to log time ``now`` (default: its last frame)."""
        bus = self.buses.get(bus_name)
        if bus is None:
            return
        if now is None or now < bus.now:
            now = bus.now
        if now - bus.last_scan < SCAN_INTERVAL:
            return
        bus.last_scan = now
        if bus.bulk_stats or bus.drop_ids:  # (process() leaves none; for safety)
            _flush_bits(bus)
        closed = bus.load.advance(now)
        if closed:
            self._windows_closed(bus, closed)
        if bus.controller.advance(now):  # error-warning / passive decays when quiet
            self._controller_recovered(bus, bus.controller.since or now)
        for device in self.devices.values():
            if device.bus != bus_name:
                continue
            if (
                device.online
                and device.judged
                and device.last_seen is not None
                and now - device.last_seen > device.threshold
            ):
                self._device_offline(device, device.last_seen)
            elif device.first_seen is None:
                device.dirty = True  # its command counters move (no frame of its own does)
                if not device.unanswered:
                    self._check_unanswered(device, now)
        self.heartbeats.advance(bus_name, now)
        self._check_roster(bus, now)

    def advance_all(self) -> None:
        for name in self.buses:
            self.advance(name)

    # ------------------------------------------------------------------ commanded devices
    def _first_command(self, device: DeviceState) -> tuple[float, int] | None:
        if not device.command_apis:
            return None
        first = min(s.first_t for s in device.command_apis)
        return first, sum(s.frames for s in device.command_apis)

    def _check_unanswered(self, device: DeviceState, now: float) -> None:
        """Commanded for UNANSWERED_AFTER with no frame back: one device_unanswered,
        stamped at first command + UNANSWERED_AFTER whenever it is noticed."""
        cmd = self._first_command(device)
        if cmd is None:
            return
        first, count = cmd
        if now - first > UNANSWERED_AFTER and count >= 2:
            self._unanswered(device, first, count)

    def _unanswered(self, device: DeviceState, first: float, count: int) -> None:
        device.unanswered = True
        device.dirty = True
        if f"device_missing:{device.key}" in self.alarms:
            return  # the roster's device_missing tells this story already
        ref = self.device_ref(device)
        self._emit(
            first + UNANSWERED_AFTER,
            device.bus,
            "device_unanswered",
            "warning",
            f"robot code commands {ref.label} but it never answers: wrong CAN id, "
            "unplugged or unpowered",
            ref,
            alarm_key=f"device_unanswered:{device.key}",
            first_command=round(first, 6),
            commands=count,
        )

    def _first_evidence(self, device: DeviceState, t: float) -> None:
        """The device's first frame of its own, at ``t``."""
        if not device.listed:
            self._list(device, t)
        if not device.unanswered:
            cmd = self._first_command(device)
            if cmd is not None and t - cmd[0] > UNANSWERED_AFTER and cmd[1] >= 2:
                self._unanswered(device, *cmd)  # it answered, but only after the deadline
        if self.alarms.clear(f"device_unanswered:{device.key}") is not None:
            ref = self.device_ref(device)
            cmd = self._first_command(device)
            waited = t - cmd[0] if cmd is not None else 0.0
            self._emit(
                t,
                device.bus,
                "device_answered",
                "info",
                f"{ref.label} answers now, {waited:.1f} s after the first command",
                ref,
                waited_ms=round(waited * 1000.0, 1),
            )
        self._device_first_heard(device, t)

    # ------------------------------------------------------------------ context
    @property
    def decoders(self) -> Decoders:
        """The one decoder set (DBCs over frame specs) every path decodes with."""
        cached = self._decoders
        if cached is None or cached[0] is not self.dbc or cached[1] is not self.frame_specs:
            cached = self._decoders = (
                self.dbc,
                self.frame_specs,
                Decoders(self.frame_specs, self.dbc),
            )
        return cached[2]

    def device_ref(self, device: DeviceState) -> DeviceRef:
        refresh_identity(device, self.spec, self.models, self.roster)
        entry = (
            self.roster.lookup(
                device.bus, device.device_type, device.manufacturer, device.device_number
            )
            if self.roster
            else None
        )
        return DeviceRef(
            device.bus,
            device.device_type,
            device.manufacturer,
            device.device_number,
            entry.name if entry else None,
            device.label,
        )

    def pdh_channel(self, device: DeviceState) -> int | None:
        """The roster's PDH/PDP channel that powers it (None: not in the roster or not given)."""
        if self.roster is None:
            return None
        entry = self.roster.lookup(
            device.bus, device.device_type, device.manufacturer, device.device_number
        )
        return entry.pdh_channel if entry else None

    def device_model(self, device: DeviceState) -> str | None:
        """The roster's model, else the one its frames show (e.g. "SPARK MAX/Flex")."""
        refresh_identity(device, self.spec, self.models, self.roster)
        return device.model

    def device_layout(self, device: DeviceState) -> str | None:
        """The frame-spec model its payloads decode with (e.g. "SPARK (fw 25+)"), else
        its model (a roster model a spec knows)."""
        refresh_identity(device, self.spec, self.models, self.roster)
        return device.layout or device.model

    def device_label(self, device: DeviceState | DeviceRef) -> str:
        """How a person names it: "Left drive leader (SPARK MAX #12)", "PDH #1"."""
        if isinstance(device, DeviceRef):
            state = self.addresses.get(device.key)
            if state is None:
                return device.label or f"{device.key}"
            device = state
        refresh_identity(device, self.spec, self.models, self.roster)
        return device.label

    def match_context(self, bus: str, t: float | None = None) -> MatchContext | None:
        """Match context on ``bus`` at log time ``t`` (default: the latest heartbeat)."""
        match = self.matches.get(bus)
        if match is None:
            return None
        hb = match.latest if t is None else match.at(t)
        if hb is None:
            return None
        return MatchContext(
            hb.mode,
            hb.match_number,
            hb.match_time,
            hb.tournament_type,
            self.spec.tournament_short.get(hb.tournament_type, ""),
        )

    def _emit(
        self,
        t: float,
        bus: str,
        kind: str,
        severity: Severity,
        message: str,
        device: DeviceRef | None = None,
        fold_key: str | None = None,
        alarm_key: str | None = None,
        extra: dict[str, Any] | None = None,
        **fields: Any,
    ) -> Event:
        if extra:
            fields.update(extra)
        match = self.match_context(bus, t)
        text = f"{message}, {match.describe()}" if match else message
        event = self.events.emit(
            t, bus, kind, severity, text, device, match, fold_key=fold_key, **fields
        )
        if alarm_key is not None:
            self.alarms.raise_alarm(Alarm(alarm_key, kind, severity, t, bus, text, device, match))
        return event

    def device_label_of(self, key: str) -> str:
        """The label of the device at address ``key`` (the key itself if unknown)."""
        state = self.addresses.get(key)
        return self.device_label(state) if state is not None else key

    # ------------------------------------------------------------------ devices
    def _device_first_heard(self, device: DeviceState, t: float) -> None:
        missing_key = f"device_missing:{device.key}"
        if missing_key in self.alarms:
            self.alarms.clear(missing_key)
            ref = self.device_ref(device)
            self._emit(t, device.bus, "device_found", "info", f"{ref.label} heard", ref)
        if self.roster is not None and device.bus in self._roster_buses:
            entry = self.roster.lookup(
                device.bus, device.device_type, device.manufacturer, device.device_number
            )
            if entry is None and device.key not in self._unexpected_seen:
                self._unexpected_seen.add(device.key)
                ref = self.device_ref(device)
                self._emit(
                    t,
                    device.bus,
                    "device_unexpected",
                    "warning",
                    f"{ref.label} is not in the roster",
                    ref,
                )

    def _device_offline(self, device: DeviceState, last_seen: float) -> None:
        device.online = False
        device.dirty = True
        ref = self.device_ref(device)
        t = last_seen + device.threshold
        event = self._emit(
            t,
            device.bus,
            "device_offline",
            "critical",
            f"{ref.label} offline (silent > {device.threshold * 1000:.0f} ms)",
            ref,
            alarm_key=f"device_offline:{device.key}",
            threshold_ms=round(device.threshold * 1000.0, 1),
            last_seen=last_seen,
        )
        self.health.device_offline(device, last_seen, t, event)

    def _device_online(self, device: DeviceState, t: float, gap: float) -> None:
        device.online = True
        device.dirty = True
        device.outages += 1
        device.outage_end = t
        device.longest_outage = max(device.longest_outage, gap)
        self.alarms.clear(f"device_offline:{device.key}")
        self.health.device_online(device, t, gap)
        ref = self.device_ref(device)
        self._emit(
            t,
            device.bus,
            "device_online",
            "info",
            f"{ref.label} back online after {gap * 1000:.0f} ms",
            ref,
            outage_ms=round(gap * 1000.0, 1),
        )

    def _check_roster(self, bus: BusState, now: float) -> None:
        if (
            self.roster is None
            or bus.name in self._roster_checked
            or bus.first_t is None
            or now - bus.first_t < MISSING_AFTER
        ):
            return
        self._roster_checked.add(bus.name)
        t = bus.first_t + MISSING_AFTER
        for entry in self.roster.entries:
            if entry.bus != bus.name:
                continue
            key = f"{entry.bus}/{entry.device_type}/{entry.manufacturer}/{entry.device_number}"
            device = self.addresses.get(key)
            if device is not None and device.first_seen is not None and device.first_seen <= t:
                continue
            if device is not None and device.listed:
                ref = self.device_ref(device)
                commanded = device.first_seen is None and bool(device.command_apis)
            else:
                ref = DeviceRef(
                    entry.bus,
                    entry.device_type,
                    entry.manufacturer,
                    entry.device_number,
                    entry.name,
                    _roster_label(self.spec, entry),
                )
                commanded = False
            why = (
                ": robot code commands it but it never answers (wrong CAN id, unplugged or "
                "unpowered)"
                if commanded
                else ""
            )
            self._emit(
                t,
                bus.name,
                "device_missing",
                "warning",
                f"{ref.label} not heard within {MISSING_AFTER:.0f} s{why}",
                ref,
                alarm_key=f"device_missing:{key}",
            )

    def _nonconforming(self, bus: str, frame: Frame, f: FrcId) -> None:
        if (bus, frame.arbitration_id) in self._nonconforming_seen:
            return
        self._nonconforming_seen.add((bus, frame.arbitration_id))
        why = []
        if f.device_type in self.spec.device_type_reserved:
            why.append(f"reserved device type {f.device_type}")
        if f.manufacturer in self.spec.manufacturer_reserved:
            why.append(f"reserved manufacturer {f.manufacturer}")
        self._emit(
            frame.timestamp,
            bus,
            "nonconforming_id",
            "warning",
            f"id 0x{frame.arbitration_id:08X}: {' and '.join(why)}",
            None,
            arbitration_id=frame.arbitration_id,
        )

    def _broadcast(self, bus: BusState, frame: Frame) -> None:
        f = decode_id(frame.arbitration_id)
        if f.api_class == 0:
            name = self.spec.broadcast_name(f.api_index)
            known = self.spec.broadcasts.get(f.api_index)
            severity: Severity = "critical" if known and known.severity == "critical" else "info"
        else:
            name, severity = f"Reserved (class {f.api_class} index {f.api_index})", "info"
        self._emit(
            frame.timestamp,
            bus.name,
            "broadcast",
            severity,
            f"Broadcast {name} (id 0x{frame.arbitration_id:08X})",
            fold_key=f"broadcast:{bus.name}:{frame.arbitration_id}",
            broadcast=name,
            api_index=f.api_index,
            arbitration_id=frame.arbitration_id,
        )

    # ------------------------------------------------------------------ bus health
    def _error_frame(self, bus: BusState, frame: Frame) -> None:
        bus.error_frames += 1
        self.error_frames += 1
        self.match_log.error_frame(frame.timestamp)
        bus.dirty = True
        info = decode_error_frame(frame.arbitration_id, frame.data)
        if info.is_bus_off:
            bus.errors["bus_off"] += 1
        elif "bus_error" in info.classes:
            bus.errors["bus_error"] += 1
        elif "controller" in info.classes:
            bus.errors["controller"] += 1
        else:
            bus.errors["other"] += 1
        detail = info.describe()
        t = frame.timestamp
        controller = bus.controller
        was = controller.state
        changed = controller.on_error_frame(t, info, detail)
        bus.load.error_frames += 1  # the load chart's error markers
        if info.is_bus_off:
            bus.load.bus_off = True
            if bus.state != "bus_off":
                bus.state = "bus_off"
                self.alarms.clear(f"bus_state:{bus.name}")  # bus_off says more
                self._emit(
                    t,
                    bus.name,
                    "bus_off",
                    "critical",
                    f"Bus off on {bus.name}: the CAN controller stopped ({detail})",
                    fold_key=f"bus_off:{bus.name}",
                    alarm_key=f"bus_off:{bus.name}",
                    error_class=list(info.classes),
                )
            return
        if changed:
            if controller.state != "error-active":
                self._controller_state(bus, t)
            elif was == "bus-off":
                self._bus_recovered(bus, t)
            else:
                self._controller_recovered(bus, t)
        self._emit(
            t,
            bus.name,
            "bus_error",
            "warning",
            f"CAN error on {bus.name}: {detail}",
            fold_key=f"bus_error:{bus.name}:{frame.arbitration_id}:{frame.data.hex()}",
            error_class=list(info.classes),
            controller=list(info.controller),
        )

    def _controller_state(self, bus: BusState, t: float) -> None:
        """The controller entered error-warning or error-passive (controller.py)."""
        c = bus.controller
        bus.state = BUS_STATE[c.state]
        bus.dirty = True
        counters = f", TEC {c.tec} REC {c.rec}" if c.tec is not None else ""
        self._emit(
            t,
            bus.name,
            "bus_state",
            "warning",
            f"CAN controller on {bus.name} {c.state}{counters}: {MEANING[c.state]}",
            alarm_key=f"bus_state:{bus.name}",
            state=c.state,
            reason=c.reason,
            tec=c.tec,
            rec=c.rec,
        )

    def _controller_recovered(self, bus: BusState, t: float) -> None:
        """Back to error-active from warning / passive (a report, or QUIET_S of quiet)."""
        bus.state = "ok"
        bus.dirty = True
        if self.alarms.clear(f"bus_state:{bus.name}") is not None:
            self._emit(
                t,
                bus.name,
                "bus_recovered",
                "info",
                f"CAN controller on {bus.name} back to error-active ({bus.controller.reason})",
                state="error-active",
                reason=bus.controller.reason,
            )

    def _bus_recovered(self, bus: BusState, t: float) -> None:
        bus.state = "ok"
        bus.dirty = True
        bus.controller.traffic(t)
        if self.alarms.clear(f"bus_off:{bus.name}") is not None:
            self._emit(t, bus.name, "bus_recovered", "info", f"{bus.name} recovered from bus off")

    def _windows_closed(self, bus: BusState, windows: list[LoadWindow]) -> None:
        bus.dirty = True
        threshold = self.settings.bus_load_threshold
        key = f"bus_load_high:{bus.name}"
        for w in windows:
            self.match_log.bus_load(w.start + 1.0, w.utilization)
            high = w.utilization > threshold
            if high and key not in self.alarms:
                self._emit(
                    w.start + 1.0,
                    bus.name,
                    "bus_load_high",
                    "warning",
                    f"{bus.name} bus load {w.utilization * 100:.0f} % over {threshold * 100:.0f} %"
                    " for a full second",
                    alarm_key=key,
                    utilization=round(w.utilization, 4),
                )
            elif not high and key in self.alarms:
                self.alarms.clear(key)
                self._emit(
                    w.start + 1.0,
                    bus.name,
                    "bus_load_normal",
                    "info",
                    f"{bus.name} bus load back to {w.utilization * 100:.0f} %",
                    utilization=round(w.utilization, 4),
                )
        # device rates follow the bus's 1 s windows (log time)
        # the frame that closed the windows belongs to the next one; with several
        # windows closed at once only the first had frames
        for device in self.devices.values():
            if device.bus == bus.name:
                ring = device.rate_windows
                ring.append(device.frames - device.frames_at_window)
                ring.extend([0] * min(len(windows) - 1, RATE_WINDOWS))  # idle seconds
                device.frames_per_s = sum(ring) / len(ring)
                device.frames_at_window = device.frames
                device.dirty = True


def _merged_median(stats: IdStats, merge_below: float) -> float | None:
    """Median interval of ``stats`` with intervals shorter than ``merge_below`` merged
    into the next one (a frame sent twice a few ms apart is one send)."""
    merged: list[float] = []
    acc = 0.0
    for dt in stats.intervals:
        acc += dt
        if acc >= merge_below:
            merged.append(acc)
            acc = 0.0
    if not merged:
        return None
    merged.sort()
    n = len(merged)
    mid = n // 2
    return merged[mid] if n % 2 else (merged[mid - 1] + merged[mid]) / 2.0


def _roster_label(spec: SpecTables, entry: RosterEntry) -> str:
    """A roster device never heard, named as a heard one would be."""
    thing = what(spec, entry.model, entry.device_type, entry.manufacturer)
    return label(entry.name, thing, entry.device_number)
