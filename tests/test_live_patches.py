"""Device patches in deltas, tick by tick without a server (a fake monotonic clock).

The demo robot's frames go through a LiveRuntime; every delta is validated by the
protocol models, then merged by a tiny reference reducer (``merge_device``, what the
dashboard's reducers.ts does). Invariant: after each delta, a client holds exactly
the devices as last broadcast, whenever it took its snapshot; at the end (a few quiet
seconds) that is the REST state.
"""

from __future__ import annotations

import itertools
import json
import zlib
from pathlib import Path
from typing import Any

from pydantic import TypeAdapter

from canwatch.config import Settings
from canwatch.frame import Frame
from canwatch.live import LiveRuntime
from canwatch.live.delta import COUNTER_INTERVAL, device_patch
from canwatch.protocol import ServerMessage
from canwatch.sources.demo import DemoRobot
from tests.scenario import HEARTBEAT, heartbeat_payload
from tests.test_api import SPARK12_STATUS1

SERVER_MESSAGE: TypeAdapter[Any] = TypeAdapter(ServerMessage)
_NAMED = ("signals", "units")


# ---------------------------------------------------------------- reference merge
def merge_api(held: dict[str, Any] | None, patch: dict[str, Any]) -> dict[str, Any]:
    if held is None:
        return dict(patch)  # a new api comes whole
    out = dict(held)
    for field, value in patch.items():
        if field in _NAMED:
            named = dict(held[field])
            for name, v in value.items():
                if v is None:
                    named.pop(name, None)
                else:
                    named[name] = v
            out[field] = named
        else:
            out[field] = value
    return out


def merge_device(held: dict[str, Any], patch: dict[str, Any]) -> dict[str, Any]:
    """A DevicePatch over the device as held (docs/protocol.md, "Device patches")."""
    out = dict(held)
    for field, value in patch.items():
        if field != "apis":
            out[field] = value
            continue
        apis = {a["api_id"]: a for a in held["apis"]}
        for api in value:
            apis[api["api_id"]] = merge_api(apis.get(api["api_id"]), api)
        out["apis"] = [apis[i] for i in sorted(apis)]
    return out


def apply_devices(devices: dict[str, dict[str, Any]], delta: dict[str, Any]) -> None:
    devices.update({d["key"]: d for d in delta["devices"]})
    for patch in delta["device_patches"]:
        assert patch["key"] in devices, f"patch without a base: {patch['key']}"
        devices[patch["key"]] = merge_device(devices[patch["key"]], patch)


# ---------------------------------------------------------------- driving a runtime
class Driver:
    """Feeds frames and ticks a runtime on a fake clock (10 Hz, log time = fake time)."""

    def __init__(self, tmp_path: Path, frames: list[Frame]) -> None:
        settings = Settings(record_dir=tmp_path / "rec", frontend_dist=tmp_path / "none")
        self.runtime = LiveRuntime(settings, [])
        self.interval = 1.0 / settings.delta_hz
        self.frames = sorted(frames, key=lambda f: f.timestamp)
        self.t0 = self.frames[0].timestamp
        self.i = 0
        self.now = 0.0
        self.sizes: list[int] = []

    def tick(self) -> dict[str, Any]:
        rt = self.runtime
        until = self.t0 + self.now + self.interval
        batch = []
        while self.i < len(self.frames) and self.frames[self.i].timestamp < until:
            batch.append(self.frames[self.i])
            self.i += 1
        if batch:
            rt.pipeline.feed(batch)
        self.now += self.interval
        rt.tick_count += 1
        rt._advance_clocks()
        text = rt.delta.build(self.now).text(rt.tick_count)
        self.sizes.append(len(text))
        SERVER_MESSAGE.validate_json(text)
        delta: dict[str, Any] = json.loads(text)
        return delta

    def snapshot(self) -> dict[str, dict[str, Any]]:
        text = self.runtime.snapshot(1).model_dump_json()
        SERVER_MESSAGE.validate_json(text)
        return {d["key"]: d for d in json.loads(text)["devices"]}


def test_patches_over_any_snapshot_rebuild_the_broadcast_and_then_the_rest_state(
    tmp_path: Path,
) -> None:
    driver = Driver(tmp_path, list(DemoRobot(seed=3).frames(8.0)))
    rt = driver.runtime
    clients: list[dict[str, dict[str, Any]]] = []
    patches = fields_patched = 0
    for n in range(110):  # 8 s of robot, then 3 s without frames (the last sends go out)
        delta = driver.tick()
        for client in clients:
            apply_devices(client, delta)
        patches += len(delta["device_patches"])
        fields_patched += sum(len(p) for p in delta["device_patches"])
        broadcast = {d["key"]: d for d in rt.delta.broadcast_devices()}
        for client in clients:
            assert client == broadcast
        if n % 7 == 3:
            # a new client mid-stream (mid-second, between counters-only sends)
            clients.append(driver.snapshot())
    assert len(clients) > 10 and patches > 100
    devices = len(rt.monitor.devices)
    assert devices >= 18  # the demo's 18 devices (the controller's own frames are none)
    # patches are small: on average a handful of fields, not the whole device
    assert fields_patched / patches < 8, fields_patched / patches
    rest = {d["key"]: d for d in rt.device_dicts()}
    for client in clients:
        assert client == rest


def test_a_value_that_flips_back_between_broadcasts_is_not_lost(tmp_path: Path) -> None:
    """ABA: payload A at a broadcast, B when a client takes its snapshot, A again at the
    next broadcast. That patch has no last_data (A == A), so a snapshot of the live
    state would leave the client on B for good; the broadcast state is right."""
    a, b = bytes(8), bytes([0xFF] * 8)
    t0 = 1000.0
    frames = [Frame(round(t0 + n * 0.02, 6), "can_s0", SPARK12_STATUS1, a) for n in range(50)]
    driver = Driver(tmp_path, frames)
    rt = driver.runtime
    key = "can_s0/2/5/12"
    for _ in range(10):
        driver.tick()
    sent = rt.delta.sent_devices[key]
    while rt.tick_count % rt.delta.counter_slots != sent.slot:  # up to its counters-only send
        driver.tick()
    rt.pipeline.feed([Frame(t0 + 1.01, "can_s0", SPARK12_STATUS1, b)])
    client = driver.snapshot()  # live state: B; broadcast state: A
    rt.pipeline.feed([Frame(t0 + 1.02, "can_s0", SPARK12_STATUS1, a)])
    for _ in range(30):
        apply_devices(client, driver.tick())
    rest = {d["key"]: d for d in rt.device_dicts()}
    assert rest[key]["apis"][0]["last_data"] == a.hex()
    assert client == rest


def test_a_quiet_devices_share_of_the_bus_follows_the_other_devices(tmp_path: Path) -> None:
    """A device's load share is its bits over the whole bus's: it moves when only the
    other devices send. A device that went quiet (offline, or its last frame one tick
    before the others' at the end of a replay) is re-sent in its counters slot when the
    bus's bits moved since its broadcast, so the dashboard's share is the REST share
    (CI once read 0.11128 for 0.11126 at the end of a replay)."""
    t0 = 1000.0
    quiet = SPARK12_STATUS1  # SPARK #12: 1 s of status frames, then silence
    busy = SPARK12_STATUS1 & ~0x3F | 13  # SPARK #13: sends on for 4 s
    frames = [Frame(round(t0 + n * 0.02, 6), "can_s0", quiet, bytes(8)) for n in range(50)]
    frames += [Frame(round(t0 + n * 0.02 + 0.01, 6), "can_s0", busy, bytes(8)) for n in range(200)]
    driver = Driver(tmp_path, frames)
    rt = driver.runtime
    client = driver.snapshot()
    for _ in range(60):  # 4 s of frames, then 2 s without (the last sends go out)
        apply_devices(client, driver.tick())
    rest = {d["key"]: d for d in rt.device_dicts()}
    key = "can_s0/2/5/12"
    assert rest[key]["status"] == "offline"
    assert rest[key]["load_share"] == 0.2  # 50 of the bus's 250 frames, all alike
    assert client[key]["load_share"] == rest[key]["load_share"]
    assert client == rest


def test_the_heartbeats_age_follows_the_bus_clock_once_a_second(tmp_path: Path) -> None:
    """A bus's Match is re-sent when the heartbeat's content changes or it flips ok <->
    lost; its age_ms also moves with the bus's clock alone (the heartbeat stopped while
    the devices go on, or the last frames of a replay came after its last heartbeat),
    so it goes out once a second like a counter. Before, the dashboard kept the age of
    the flip (about 100 ms) while REST counted on (CI read 0.0 for 10.0 at the end of a
    replay)."""
    t0 = 1000.0
    beat = heartbeat_payload(enabled=True, match_time=100)
    frames = [Frame(round(t0 + n * 0.02, 6), "can_s0", HEARTBEAT, beat) for n in range(50)]
    frames += [
        Frame(round(t0 + n * 0.02 + 0.01, 6), "can_s0", SPARK12_STATUS1, bytes(8))
        for n in range(150)
    ]
    driver = Driver(tmp_path, frames)
    rt = driver.runtime
    client: dict[str, dict[str, Any]] = {}
    ages: list[float] = []
    for _ in range(60):  # 1 s of heartbeats, 2 more of devices, 3 s without frames
        for m in driver.tick()["match"]:
            client[m["bus"]] = m
            ages.append(m["age_ms"])
    (rest,) = rt.match_dicts()
    assert rest["heartbeat_ok"] is False and rest["age_ms"] > 1900
    assert client["can_s0"] == rest
    assert sum(a > 500 for a in ages) >= 2  # the lost heartbeat's age counted on, each second


def test_counters_only_sends_are_spread_over_the_second(tmp_path: Path) -> None:
    driver = Driver(tmp_path, list(DemoRobot(seed=3).frames(6.0)))
    rt = driver.runtime
    sends: dict[str, list[float]] = {}
    per_tick: list[int] = []
    for _ in range(60):
        delta = driver.tick()
        per_tick.append(len(delta["device_patches"]))
        for p in delta["device_patches"]:
            if "status" not in p:  # counters-only: the rate limit applies
                sends.setdefault(p["key"], []).append(driver.now)
    devices = len(rt.monitor.devices)
    steady = per_tick[20:]
    # no tick carries (nearly) every device; most ticks carry some
    assert max(steady) < devices * 0.5, (max(steady), devices)
    assert sum(n > 0 for n in steady) > len(steady) / 2, steady
    slots = rt.delta.counter_slots
    for key, times in sends.items():
        gaps = [b - a for a, b in itertools.pairwise(times)]
        assert all(g >= COUNTER_INTERVAL - 0.06 for g in gaps), (key, gaps)
        slot = zlib.crc32(key.encode()) % slots
        assert all(round(t / driver.interval) % slots == slot for t in times), key


def test_device_patch_shapes() -> None:
    api = {"api_id": 97, "frames": 1, "signals": {"a": 1.0, "b": True}, "units": {"a": "V"}}
    before = {"key": "k", "name": None, "frames": 1, "apis": [api]}
    assert device_patch(before, before) is None
    after = {
        "key": "k",
        "name": "intake",
        "frames": 1,
        "apis": [
            {**api, "signals": {"a": 1, "c": 2.0}},  # 1.0 -> 1 is a change on the wire
            {"api_id": 98, "frames": 1, "signals": {}, "units": {}},
        ],
    }
    patch = device_patch(before, after)
    assert patch == {
        "key": "k",
        "name": "intake",
        "apis": [
            {"api_id": 97, "signals": {"a": 1, "b": None, "c": 2.0}},
            {"api_id": 98, "frames": 1, "signals": {}, "units": {}},
        ],
    }
    assert merge_device(before, patch) == after


def test_deltas_carry_this_matchs_battery_minimum_as_it_falls(tmp_path: Path) -> None:
    """The match bar's "min" rides the delta's match entry: each new low is sent, and the
    client ends with the match log's minimum."""
    from tests import realtraffic as rtf

    phases = [rtf.Phase(0.0, match_number=7), rtf.Phase(0.5, enabled=True, match_number=7)]
    frames = rtf.merged(rtf.heartbeats(0.0, 4.0, phases=phases), rtf.pdh(1, 0.0, 4.0))
    d = Driver(tmp_path, frames)
    sent: list[float | None] = []
    while d.i < len(d.frames):
        sent += [m["match_min_voltage"] for m in d.tick()["match"]]
    lows = [v for v in sent if v is not None]
    assert lows, sent
    assert lows == sorted(lows, reverse=True)  # a minimum only falls within a match
    assert lows[-1] == d.runtime.monitor.match_log.current_min_voltage
