"""Device health from decoded payloads: vendor faults, brownouts, resets, breakers,
duplicate ids, firmware, and the root-cause hint of a dropout; frame timestamps only.

The rules are data (:mod:`canwatch.monitor.health_rules`, ``shared/frc/health.json``).
The monitor hands this engine a device's watched frame only when its payload changed
(fault bits, voltages and serials change rarely), so the hot path pays one attribute
test per frame. Every judgment is an edge between two decoded payloads of the same id,
or a comparison with the frames before a device's own last frame, so a replay at any
speed and in any batch sizes gives the same events.

- ``device_fault`` (active faults, listed), ``sticky_fault`` (latched faults, once per
  power-up), ``device_reset`` (a reset flag rising; critical while enabled);
- ``brownout``: one episode per bus from the first sign (a PDH/PDP voltage under the
  warning level, a device's brownout flag) to the last, with ``min_voltage`` and
  ``duration_ms`` kept up to date on the one event;
- ``breaker_fault``: a PDH channel's breaker flag, or (``inferred``) a channel whose
  current fell to 0 as the roster device on it went silent;
- ``duplicate_device``: a vendor's CAN id conflict flag, or two serials on one address;
- ``firmware_mismatch``: devices of one model on different firmware (info);
- the hint on ``device_offline``: lost power, lost CAN, brownout, or what several
  devices that dropped together share (bus, the roster's wiring order).

Why one long module (~770 lines): every judgment above reads the same per-device health
state and brownout episode, and the dropout hint needs all of them at once (a reset, a
breaker, a brownout, the devices silent beside it); split, each part would re-derive it.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

from canwatch.monitor.events import SEVERITY_RANK, Event, Severity
from canwatch.monitor.health_rules import FlagRule, FrameWatch, HealthRules, load_health_rules

if TYPE_CHECKING:
    from canwatch.decode.signals import FrameSpec
    from canwatch.monitor.monitor import Monitor
    from canwatch.monitor.roster import RosterEntry
    from canwatch.monitor.state import DeviceState, IdStats

REARM = 5.0  # a fault told again only after it was clear this long (s)
DUPLICATE_WINDOW = 10.0  # two serials on one address within this long: two devices
CURRENT_RING = 256  # current samples kept per power channel (about 5 s at 20 ms)
GROUP_WINDOW = 0.25  # devices whose last frames are this close dropped together
BROWNOUT_NEAR = 0.5  # a dropout this close to a brownout is told as the brownout
BEFORE = 1.0  # a channel "carried current" in this long before its device's last frame


@dataclass(frozen=True, slots=True)
class _Plan:
    flags: FrameSpec | None
    flag_mask: int
    values: FrameSpec | None


@dataclass(slots=True)
class DeviceHealth:
    flags: dict[str, bool] = field(default_factory=dict)
    active: dict[str, FlagRule] = field(default_factory=dict)  # words -> rule
    cleared_at: dict[str, float] = field(default_factory=dict)  # words -> t
    sticky_told: set[str] = field(default_factory=set)
    serials: dict[int, float] = field(default_factory=dict)  # serial -> last seen
    duplicate_told: bool = False
    firmware: str | None = None
    resets: int = 0
    offline_event: Event | None = None
    offline_last_seen: float = 0.0
    returned: bool = False  # back from an outage; the next reset flags decide why


@dataclass(slots=True)
class Episode:
    """One brownout on one bus."""

    start: float
    event: Event
    suffix: str
    device: str
    min_voltage: float | None = None
    end: float | None = None
    voltage_low: bool = False
    flags: dict[tuple[str, str], str] = field(default_factory=dict)  # (key, signal) -> label
    sources: list[str] = field(default_factory=list)  # devices that flagged it
    voltage_by: str | None = None  # the PDH / PDP that measured the dip
    severity: Severity = "warning"


class HealthWatch:
    """The engine; the monitor owns one."""

    def __init__(self, monitor: Monitor, rules: HealthRules | None = None) -> None:
        self.monitor = monitor
        self.rules = rules or load_health_rules()
        s = monitor.settings
        self.warning_volts = s.brownout_warning
        self.critical_volts = s.brownout_critical
        self.devices: dict[str, DeviceHealth] = {}
        self.episodes: dict[str, Episode] = {}  # open, by bus
        self.past: list[Episode] = []  # closed (bounded)
        self.voltage: dict[str, tuple[float, float, str]] = {}  # bus -> (t, V, device key)
        self.implausible_voltage = 0
        # (power device key, channel) -> (t, amps) samples
        self.currents: dict[tuple[str, int], deque[tuple[float, float]]] = {}
        self.breakers: set[tuple[str, int]] = set()  # tripped now
        self.firmware: dict[str, dict[str, str]] = {}  # group -> device key -> version
        self.firmware_told: dict[str, frozenset[str]] = {}
        # what to decode, per watched frame and the device's layout (its model's spec)
        self._plans: dict[tuple[int, str | None], _Plan] = {}
        self._flag_bits: dict[tuple[str, int], int] = {}

    # ------------------------------------------------------------------ wiring
    def watch_for(self, device_type: int, manufacturer: int, api: int) -> FrameWatch | None:
        return self.rules.watches.get((device_type, manufacturer, api))

    def state(self, device: DeviceState) -> DeviceHealth:
        h = self.devices.get(device.key)
        if h is None:
            h = self.devices[device.key] = DeviceHealth()
        return h

    def active_faults(self, key: str) -> list[dict[str, Any]]:
        """The device's faults now, as chips: active ones, then sticky ones."""
        h = self.devices.get(key)
        if h is None:
            return []
        out = [
            {"words": w, "severity": r.severity, "state": "active", "meaning": r.meaning,
             "check": r.check}
            for w, r in h.active.items()
        ]  # fmt: skip
        for w in sorted(h.sticky_told):
            out.append({"words": w, "severity": "info", "state": "sticky", "meaning": "",
                        "check": ""})  # fmt: skip
        return out

    # ------------------------------------------------------------------ frames
    def frame(self, stats: IdStats, t: float, data: bytes) -> None:
        watch: FrameWatch = stats.watch  # type: ignore[assignment]
        device = stats.device
        if device is None:
            return
        plan = self._plans.get((id(watch), device.layout))
        if plan is None:
            m = self.monitor
            spec = m.frame_specs.frame_for(
                watch.device_type, watch.manufacturer, watch.api, device.layout or watch.model
            ) or m.frame_specs.frame_for(
                watch.device_type, watch.manufacturer, watch.api, watch.model
            )
            plan = self._plans[(id(watch), device.layout)] = (
                self._plan(watch, spec) if spec is not None else _Plan(None, 0, None)
            )
        h = self.state(device)
        if plan.flags is not None:
            # flags only when one of their bits changed (or right after an outage: the
            # reset flags then tell lost power from lost CAN)
            bits = int.from_bytes(data, "little") & plan.flag_mask
            key = (device.key, watch.api)
            if self._flag_bits.get(key) != bits or h.returned:
                self._flag_bits[key] = bits
                self._flags(device, h, watch, plan.flags.decode(data), t)
        if plan.values is None:
            return
        values = plan.values.decode(data)
        if not values:
            return
        if watch.voltage is not None:
            v = values.get(watch.voltage)
            if isinstance(v, int | float) and not isinstance(v, bool):
                self._voltage(device, t, float(v))
        for sig, ch in watch.currents:
            amps = values.get(sig)
            if isinstance(amps, int | float) and not isinstance(amps, bool):
                ring = self.currents.get((device.key, ch))
                if ring is None:
                    ring = self.currents[(device.key, ch)] = deque(maxlen=CURRENT_RING)
                ring.append((t, float(amps)))
        if watch.identity is not None:
            serial = values.get(watch.identity)
            if isinstance(serial, int) and not isinstance(serial, bool):
                self._serial(device, h, serial, t)
        if watch.firmware is not None:
            try:
                version = watch.firmware.version.format(**values)
            except (KeyError, ValueError):
                version = None
            if version is not None:
                self._firmware(device, h, watch.firmware.group, version, t)

    def _plan(self, watch: FrameWatch, spec: FrameSpec) -> _Plan:
        """What to decode of this frame: the flag signals (checked against a bit mask
        first) and the value signals (voltage, the roster's channels, serial, firmware),
        each a frame spec of just those signals, so a 40-signal status frame costs two
        small decodes, and only when its payload changed."""
        by_name = {s.name: s for s in spec.signals}
        flag_sigs = [by_name[r.signal] for r in watch.flags if r.signal in by_name]
        mask = 0
        if all(s.byte_order == "little_endian" for s in flag_sigs):
            for s in flag_sigs:
                mask |= ((1 << s.length) - 1) << s.start
        else:
            mask = (1 << 64 * 8) - 1  # not a plain LE bit set: always decode
        roster = self.monitor.roster
        wanted = {e.pdh_channel for e in roster.entries} if roster is not None else set()
        names = [watch.voltage, watch.identity]
        names += [sig for sig, ch in watch.currents if ch in wanted]
        if watch.firmware is not None:
            names += [n for n in by_name if "{" + n + "}" in watch.firmware.version]
        value_sigs = tuple(by_name[n] for n in dict.fromkeys(names) if n and n in by_name)
        return _Plan(
            replace(spec, signals=tuple(flag_sigs)) if flag_sigs else None,
            mask,
            replace(spec, signals=value_sigs) if value_sigs else None,
        )

    def _flags(
        self,
        device: DeviceState,
        h: DeviceHealth,
        watch: FrameWatch,
        values: dict[str, Any],
        t: float,
    ) -> None:
        new_faults: list[FlagRule] = []
        gone: list[str] = []
        new_sticky: list[FlagRule] = []
        reset: FlagRule | None = None
        returned = h.returned
        h.returned = False
        had_reset_rule = False
        for rule in watch.flags:
            value = bool(values.get(rule.signal))
            prev = h.flags.get(rule.signal)
            h.flags[rule.signal] = value
            ev = rule.event
            if ev == "device_reset":
                had_reset_rule = True
                if value and prev is False and reset is None:
                    reset = rule
                elif prev and not value:  # cleared (robot code or the pit)
                    self.monitor.alarms.clear(f"device_reset:{device.key}")
            elif ev == "device_fault":
                if value and rule.words not in h.active:
                    h.active[rule.words] = rule
                    cleared = h.cleared_at.get(rule.words)
                    if cleared is None or t - cleared >= REARM:
                        new_faults.append(rule)
                elif not value and h.active.get(rule.words) is rule:
                    del h.active[rule.words]
                    h.cleared_at[rule.words] = t
                    gone.append(rule.words)
            elif ev == "sticky_fault":
                if value and rule.words not in h.sticky_told:
                    h.sticky_told.add(rule.words)
                    new_sticky.append(rule)
            elif ev == "brownout":
                self._brownout_flag(device, rule, value, t)
            elif ev == "breaker_fault":
                if value != bool(prev):
                    self._breaker(device, rule, value, t)
            elif ev == "duplicate_device":
                if value and not prev:
                    self._duplicate(device, h, t, f"{rule.words}: {rule.meaning}", rule.check)
                elif not value and prev:
                    self.monitor.alarms.clear(f"duplicate_device:{device.key}")
                    h.duplicate_told = False
        if reset is not None:
            self._reset(device, h, reset, t, returned)
        elif returned and had_reset_rule and h.offline_event is not None:
            # back from an outage with no reset flag rising: it kept its power
            ev_ = h.offline_event
            if ev_.fields.get("cause") in (None, "unknown"):
                self._set_hint(
                    ev_,
                    "lost_can",
                    "it came back without a reset, so it kept power: check its CAN wires "
                    "and connectors",
                )
        if new_faults or gone:
            self._faults_changed(device, h, new_faults, t)
        if new_sticky:
            self._sticky(device, new_sticky, t)

    # ------------------------------------------------------------------ faults
    def _faults_changed(
        self, device: DeviceState, h: DeviceHealth, new: list[FlagRule], t: float
    ) -> None:
        m = self.monitor
        key = f"device_fault:{device.key}"
        loud = [r for r in h.active.values() if r.severity != "info"]
        if not loud:
            m.alarms.clear(key)
        if not new:
            return
        ref = m.device_ref(device)
        worst = min((r.severity for r in h.active.values()), key=lambda s: SEVERITY_RANK[s])
        severity: Severity = worst  # type: ignore[assignment]
        words = list(h.active)
        checks = "; ".join(dict.fromkeys(r.check for r in new))
        m._emit(
            t,
            device.bus,
            "device_fault",
            severity,
            f"{ref.label}: {', '.join(words)}: check {checks}",
            ref,
            alarm_key=key if loud else None,
            faults=words,
            new_faults=[r.words for r in new],
            signals=[r.signal for r in new],
        )

    def _sticky(self, device: DeviceState, rules: list[FlagRule], t: float) -> None:
        m = self.monitor
        ref = m.device_ref(device)
        words = [r.words for r in rules]
        m._emit(
            t,
            device.bus,
            "sticky_fault",
            "info",
            f"{ref.label} since last power-up: {', '.join(words)}",
            ref,
            faults=words,
            signals=[r.signal for r in rules],
        )

    def _reset(
        self, device: DeviceState, h: DeviceHealth, rule: FlagRule, t: float, returned: bool
    ) -> None:
        m = self.monitor
        h.resets += 1
        h.sticky_told.clear()  # a new power-up: its sticky faults are told again
        ref = m.device_ref(device)
        match = m.match_context(device.bus, t)
        enabled = match is not None and match.mode != "disabled"
        severity: Severity = "critical" if enabled else "warning"
        after = " after its outage" if returned else ""
        m._emit(
            t,
            device.bus,
            "device_reset",
            severity,
            f"{ref.label} rebooted{after} ({rule.words}): check {rule.check}",
            ref,
            alarm_key=f"device_reset:{device.key}" if enabled else None,
            signal=rule.signal,
            enabled=enabled,
        )
        if h.offline_event is not None and (returned or t - h.offline_last_seen < 5.0):
            self._set_hint(
                h.offline_event,
                "lost_power",
                f"it rebooted when it came back ({rule.words}): it lost power; check {rule.check}",
            )

    def _duplicate(
        self, device: DeviceState, h: DeviceHealth, t: float, why: str, check: str, **extra: Any
    ) -> None:
        if h.duplicate_told:
            return
        h.duplicate_told = True
        m = self.monitor
        ref = m.device_ref(device)
        m._emit(
            t,
            device.bus,
            "duplicate_device",
            "critical",
            f"{ref.label}: two devices answer on this CAN id ({why}): {check}",
            ref,
            alarm_key=f"duplicate_device:{device.key}",
            extra=extra,
        )

    def _serial(self, device: DeviceState, h: DeviceHealth, serial: int, t: float) -> None:
        h.serials[serial] = t
        for s, seen in list(h.serials.items()):
            if t - seen > DUPLICATE_WINDOW:
                del h.serials[s]
        if len(h.serials) >= 2:
            self._duplicate(
                device,
                h,
                t,
                f"serials {', '.join(f'{s:#x}' for s in sorted(h.serials))} on one address",
                "give each device its own CAN id",
                inferred=True,
                serials=sorted(h.serials),
            )

    def _firmware(
        self, device: DeviceState, h: DeviceHealth, group: str, version: str, t: float
    ) -> None:
        h.firmware = version
        device.dirty = True
        seen = self.firmware.setdefault(group, {})
        if seen.get(device.key) == version:
            return
        seen[device.key] = version
        versions = frozenset(seen.values())
        if len(versions) < 2 or self.firmware_told.get(group) == versions:
            return
        self.firmware_told[group] = versions
        m = self.monitor
        by_version: dict[str, list[str]] = {}
        for key, v in sorted(seen.items()):
            by_version.setdefault(v, []).append(m.device_label_of(key))
        text = "; ".join(f"{v}: {', '.join(names)}" for v, names in sorted(by_version.items()))
        m._emit(
            t,
            device.bus,
            "firmware_mismatch",
            "info",
            f"{group} devices on different firmware ({text}): update them to one version",
            m.device_ref(device),
            alarm_key=f"firmware_mismatch:{group}",
            model=group,
            versions=by_version,
        )

    # ------------------------------------------------------------------ power
    def _voltage(self, device: DeviceState, t: float, v: float) -> None:
        if v < self.rules.brownout.plausible_min_volts:
            self.implausible_voltage += 1
            return
        bus = device.bus
        self.voltage[bus] = (t, v, device.key)
        self.monitor.match_log.voltage(t, v)
        ep = self.episodes.get(bus)
        margin = self.rules.brownout.recover_margin_volts
        low = v < self.warning_volts or (
            ep is not None and ep.voltage_low and v < self.warning_volts + margin
        )
        if ep is None and not low:
            return
        if ep is None:
            ep = self._open(device, t)
        if low and ep.voltage_by is None:
            ep.voltage_by = self.monitor.device_label(device)
        ep.voltage_low = low
        if low and (ep.min_voltage is None or v < ep.min_voltage):
            ep.min_voltage = v
            if v < self.critical_volts:
                ep.severity = "critical"
        self._update(bus, ep, t)

    def _brownout_flag(self, device: DeviceState, rule: FlagRule, value: bool, t: float) -> None:
        bus = device.bus
        ep = self.episodes.get(bus)
        k = (device.key, rule.signal)
        if value:
            if ep is None:
                ep = self._open(device, t)
            if k not in ep.flags:
                label = self.monitor.device_label(device)
                ep.flags[k] = label
                if label not in ep.sources:
                    ep.sources.append(label)
                if rule.severity == "critical":
                    ep.severity = "critical"
                if ep.min_voltage is None:
                    last = self.voltage.get(bus)
                    if last is not None and t - last[0] < 1.0:
                        ep.min_voltage = last[1]
            self._update(bus, ep, t)
        elif ep is not None and k in ep.flags:
            del ep.flags[k]
            self._update(bus, ep, t)

    def _open(self, device: DeviceState, t: float) -> Episode:
        m = self.monitor
        ref = m.device_ref(device)
        match = m.match_context(device.bus, t)
        suffix = f", {match.describe()}" if match else ""
        event = m._emit(
            t,
            device.bus,
            "brownout",
            "warning",
            "Brownout",
            ref,
            min_voltage=None,
            duration_ms=0.0,
            start=t,
            end=None,
            sources=[],
        )
        ep = Episode(t, event, suffix, ref.label)
        self.episodes[device.bus] = ep
        return ep

    def _update(self, bus: str, ep: Episode, t: float) -> None:
        m = self.monitor
        ongoing = ep.voltage_low or bool(ep.flags)
        ev = ep.event
        duration = max(0.0, t - ep.start)
        ev.fields["duration_ms"] = round(duration * 1000.0, 1)
        ev.fields["min_voltage"] = round(ep.min_voltage, 3) if ep.min_voltage is not None else None
        ev.fields["sources"] = list(ep.sources)
        ev.severity = ep.severity
        by = f" ({ep.voltage_by})" if ep.voltage_by else ""
        volts = f"battery down to {ep.min_voltage:.2f} V{by}" if ep.min_voltage is not None else ""
        who = ", ".join(ep.sources[:3])
        if len(ep.sources) > 3:
            who += f" and {len(ep.sources) - 3} more"
        parts = [p for p in (volts, f"reported by {who}" if who else "") if p]
        lasting = f" for {duration * 1000:.0f} ms" if not ongoing else " (ongoing)"
        ev.message = (
            f"Brownout: {'; '.join(parts)}{lasting}: check battery charge, main breaker and "
            f"power wiring{ep.suffix}"
        )
        if m.events.track_changes:
            m.events.changed[ev.seq] = ev
        key = f"brownout:{bus}"
        if ongoing:
            from canwatch.monitor.events import Alarm

            m.alarms.raise_alarm(
                Alarm(key, "brownout", ep.severity, ep.start, bus, ev.message, ev.device, ev.match)
            )
        else:
            ep.end = t
            ev.fields["end"] = t
            m.alarms.clear(key)
            del self.episodes[bus]
            self.past.append(ep)
            if len(self.past) > 64:
                del self.past[0]

    def _breaker(self, device: DeviceState, rule: FlagRule, tripped: bool, t: float) -> None:
        m = self.monitor
        ch = rule.channel if rule.channel is not None else -1
        key = f"breaker_fault:{device.key}:{ch}"
        if not tripped:
            self.breakers.discard((device.key, ch))
            m.alarms.clear(key)
            return
        self.breakers.add((device.key, ch))
        ref = m.device_ref(device)
        powered = self._on_channel(device, ch)
        what = f" (powers {powered.name})" if powered else ""
        m._emit(
            t,
            device.bus,
            "breaker_fault",
            "critical",
            f"{ref.label} channel {ch}{what}: breaker tripped: check {rule.check}",
            ref,
            alarm_key=key,
            channel=ch,
            powered=powered.name if powered else None,
            inferred=False,
        )

    def _on_channel(self, power: DeviceState, channel: int) -> RosterEntry | None:
        roster = self.monitor.roster
        if roster is None:
            return None
        for e in roster.entries:
            if e.pdh_channel == channel:
                return e
        return None

    # ------------------------------------------------------------------ dropouts
    def _power_device(self, device: DeviceState) -> DeviceState | None:
        found: list[DeviceState] = []
        for d in self.monitor.devices.values():
            if (d.device_type, d.manufacturer) in self.rules.power_devices:
                found.append(d)
        same = [d for d in found if d.bus == device.bus]
        if same:
            return same[0]
        return found[0] if len(found) == 1 else None

    def _channel_story(
        self, device: DeviceState, entry: RosterEntry, last_seen: float, t: float
    ) -> tuple[str, str] | None:
        power = self._power_device(device)
        ch = entry.pdh_channel
        if power is None or ch is None:
            return None
        if (power.key, ch) in self.breakers:
            return "lost_power", f"its breaker (channel {ch}) tripped: it lost power"
        ring = self.currents.get((power.key, ch))
        if not ring:
            return None
        # samples are kept on change only: a value holds until the next one
        now = None
        before = 0.0
        for st, amps in ring:
            if st <= t:
                now = amps
            if st <= last_seen - BEFORE:
                before = amps  # in force when the window opens
            elif st <= last_seen:
                before = max(before, amps)
        if now is None:
            return None
        lp = self.rules.lost_power
        if now < lp.zero_amps and before >= lp.flowing_amps:
            self._inferred_breaker(device, power, ch, before, t)
            return "lost_power", (
                f"its power channel {ch} fell from {before:.1f} A to 0 as it went silent: "
                "it lost power (breaker, fuse or power wire)"
            )
        if now >= lp.flowing_amps:
            return "lost_can", (
                f"its power channel {ch} still carries {now:.1f} A: it has power but its CAN "
                "went silent (CAN wires, connectors, termination at or past it)"
            )
        return "unknown", (
            f"its power channel {ch} carried no current before: cannot tell lost power from "
            "lost CAN"
        )

    def _inferred_breaker(
        self, device: DeviceState, power: DeviceState, ch: int, before: float, t: float
    ) -> None:
        if (power.key, ch) in self.breakers:
            return
        m = self.monitor
        ref = m.device_ref(power)
        label = m.device_label(device)
        m._emit(
            t,
            power.bus,
            "breaker_fault",
            "critical",
            f"{ref.label} channel {ch}: current fell from {before:.1f} A to 0 as {label} went "
            "silent: check the breaker and the power wires on that channel",
            ref,
            channel=ch,
            powered=label,
            inferred=True,
        )

    def _set_hint(self, ev: Event, cause: str, hint: str) -> None:
        ev.fields["cause"] = cause
        ev.fields["hint"] = hint
        m = self.monitor
        if m.events.track_changes:
            m.events.changed[ev.seq] = ev

    def _brownout_near(self, bus: str, last_seen: float) -> Episode | None:
        ep = self.episodes.get(bus)
        if ep is not None and ep.start - BROWNOUT_NEAR <= last_seen:
            return ep
        for past in reversed(self.past):
            end = past.end if past.end is not None else past.start
            if past.start - BROWNOUT_NEAR <= last_seen <= end + BROWNOUT_NEAR:
                return past
        return None

    def device_offline(self, device: DeviceState, last_seen: float, t: float, ev: Event) -> None:
        """The hint of one dropout, and of the group it belongs to."""
        h = self.state(device)
        h.offline_event = ev
        h.offline_last_seen = last_seen
        m = self.monitor
        entry = (
            m.roster.lookup(
                device.bus, device.device_type, device.manufacturer, device.device_number
            )
            if m.roster
            else None
        )
        ep = self._brownout_near(device.bus, last_seen)
        story: tuple[str, str] | None = None
        if ep is not None:
            low = f" (battery down to {ep.min_voltage:.2f} V)" if ep.min_voltage else ""
            story = (
                "brownout",
                f"a brownout at the same time{low}: battery, main breaker, power wiring",
            )
        elif entry is not None:
            story = self._channel_story(device, entry, last_seen, t)
        if story is None:
            story = (
                "unknown",
                "no power reading for it: give its pdh_channel in the roster to tell lost "
                "power from lost CAN",
            )
        self._set_hint(ev, *story)
        self._group(device, last_seen)

    def device_online(self, device: DeviceState, t: float, gap: float) -> None:
        h = self.state(device)
        h.returned = True
        # its next watched frames are judged even if their payload is the one from before
        # the outage (the monitor hands over changed payloads only)
        for stats in device.apis.values():
            if stats.watch is not None and stats.device is device:
                stats.prev_data, stats.last_data = stats.last_data, b""
        ev = h.offline_event
        if ev is not None:
            ev.fields["outage_ms"] = round(gap * 1000.0, 1)
            if self.monitor.events.track_changes:  # sent again (same seq) to live clients
                self.monitor.events.changed[ev.seq] = ev

    def _group(self, device: DeviceState, last_seen: float) -> None:
        members: list[tuple[DeviceState, DeviceHealth]] = []
        for key, h in self.devices.items():
            d = self.monitor.devices.get(key)
            if (
                d is None
                or d.bus != device.bus
                or h.offline_event is None
                or abs(h.offline_last_seen - last_seen) > GROUP_WINDOW
            ):
                continue
            members.append((d, h))
        if len(members) < 2:
            return
        m = self.monitor
        labels = [m.device_label(d) for d, _ in members]
        text = self._wiring(device.bus, [d for d, _ in members])
        causes = {h.offline_event.fields.get("cause") for _, h in members if h.offline_event}
        if "brownout" in causes:
            cause = "brownout"
            hint = f"{len(members)} devices dropped together during a brownout: {', '.join(labels)}"
        elif text is not None:
            cause, hint = "lost_can", text
        elif causes == {"lost_power"}:
            cause = "lost_power"
            hint = f"{len(members)} devices lost power together: {', '.join(labels)}"
        else:
            cause = "lost_can"
            hint = (
                f"{len(members)} devices on {device.bus} went silent together "
                f"({', '.join(labels)}): they share this bus; look for a CAN break or a loose "
                "connector they all sit behind"
            )
        for _, h in members:
            assert h.offline_event is not None
            h.offline_event.fields["group"] = labels
            self._set_hint(h.offline_event, cause, hint)

    def _wiring(self, bus: str, silent: list[DeviceState]) -> str | None:
        """ "everything after X went silent" when the silent devices are the tail of the
        roster's wiring order (``can_order``) on this bus."""
        roster = self.monitor.roster
        if roster is None:
            return None
        chain = sorted(
            (e for e in roster.entries if e.bus == bus and e.can_order is not None),
            key=lambda e: e.can_order or 0,
        )
        if len(chain) < 2:
            return None
        silent_keys = {(d.device_type, d.manufacturer, d.device_number) for d in silent}
        flags = [(e.device_type, e.manufacturer, e.device_number) in silent_keys for e in chain]
        if not any(flags):
            return None
        first = flags.index(True)
        if not all(flags[first:]):
            return None
        if first == 0:
            return (
                f"everything from {chain[0].name} on went silent: check the CAN wire from "
                f"the robot controller to {chain[0].name}"
            )
        return (
            f"everything after {chain[first - 1].name} went silent: check the CAN wire "
            f"between {chain[first - 1].name} and {chain[first].name}"
        )
