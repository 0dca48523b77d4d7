"""Nothing silently capped (issue 18, given to issue 14): every event in a report, and
every bound of the live server says what it let go.

``canwatch analyze`` kept the newest 10,000 events and said nothing ("Events (10000)"),
so a device's ``outages`` disagreed with the events listed. Now analyze keeps every
event; the live server's bounded histories (events, the raw-frame ring, a delta's
events) count what they dropped and say so in every answer that is cut.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from canwatch.api.app import create_app
from canwatch.cli import main
from canwatch.config import Settings
from canwatch.live import LiveRuntime
from canwatch.sources.replay import ReplaySource
from tests.scenario import frc_id
from tests.test_api import serving, wait_until

SPARK12 = frc_id(2, 5, 0x2E0, 12)
OUTAGES = 12_000  # more than the old cap (10,000) and the live default history


def write_flapping_spark(path: Path, outages: int = OUTAGES) -> None:
    """SPARK 12 sends five frames 10 ms apart, then is silent 0.7 s (> its 0.5 s
    threshold), ``outages`` + 1 times: ``outages`` outages, each one offline and one
    online event."""
    lines = []
    t = 1000.0
    for _ in range(outages + 1):
        for k in range(5):
            lines.append(f"({t + k * 0.010:.6f}) can_s0 {SPARK12:08X}#0102030405060708\n")
        t += 0.04 + 0.7
    path.write_text("".join(lines))


def test_analyze_keeps_every_event_and_outages_agree_with_them(tmp_path: Path, capsys: Any) -> None:
    log = tmp_path / "flapping.log"
    write_flapping_spark(log)
    assert main(["analyze", str(log), "--format", "json"]) == 0
    report = json.loads(capsys.readouterr().out)
    (device,) = report["devices"]
    online = [e for e in report["events"] if e["kind"] == "device_online"]
    offline = [e for e in report["events"] if e["kind"] == "device_offline"]
    assert device["outages"] == OUTAGES
    assert len(online) == OUTAGES  # one per outage, the first one too
    assert len(offline) == OUTAGES
    assert report["events_dropped"] == 0


async def test_live_history_bounds_say_what_they_dropped(tmp_path: Path) -> None:
    log = tmp_path / "flapping.log"
    write_flapping_spark(log, outages=300)  # 600 events, history of 100
    settings = Settings(
        replay=log,
        speed=0,
        record_dir=tmp_path / "rec",
        frontend_dist=tmp_path / "none",
        event_history=100,
        frame_ring=100,
    )
    app = create_app(settings)
    runtime: LiveRuntime = app.state.runtime
    async with serving(app) as client:
        await wait_until(lambda: runtime.sources_done, 10.0)
        runtime.tick()
        total = runtime.monitor.events.total
        assert total >= 600
        snapshot = runtime.snapshot(1).model_dump()
        assert snapshot["events_held"] == 100
        assert snapshot["events_dropped"] == total - 100
        assert len(snapshot["events"]) == 100

        health = (await client.get("/api/health")).json()
        assert health["events"] == {"held": 100, "limit": 100, "dropped": total - 100}
        frames = runtime.monitor.frames
        assert health["frame_ring"] == {"held": 100, "limit": 100, "dropped": frames - 100}
        assert health["ids_dropped"] == 0 and health["devices_dropped"] == 0

        everything = await client.get("/api/events", params={"limit": 10_000})
        assert len(everything.json()) == 100
        assert everything.headers["x-canwatch-truncated"] == "true"
        assert everything.headers["x-canwatch-events-dropped"] == str(total - 100)
        newest = everything.json()[-1]["t"]
        later = await client.get("/api/events", params={"since": newest})
        assert later.json() == [] and later.headers["x-canwatch-truncated"] == "false"
        cut = await client.get("/api/events", params={"since": everything.json()[0]["t"]})
        assert len(cut.json()) == 99 and cut.headers["x-canwatch-truncated"] == "false"
        few = await client.get("/api/events", params={"since": newest - 5.0, "limit": 1})
        assert len(few.json()) == 1 and few.headers["x-canwatch-truncated"] == "true"

        ring = await client.get("/api/frames", params={"limit": 10})
        assert len(ring.json()) == 10
        assert ring.headers["x-canwatch-truncated"] == "true"
        assert ring.headers["x-canwatch-frames-dropped"] == str(frames - 100)


async def test_a_small_history_that_held_everything_is_not_truncated(tmp_path: Path) -> None:
    log = tmp_path / "flapping.log"
    write_flapping_spark(log, outages=3)
    settings = Settings(
        replay=log, speed=0, record_dir=tmp_path / "rec", frontend_dist=tmp_path / "none"
    )
    app = create_app(settings)
    runtime: LiveRuntime = app.state.runtime
    async with serving(app) as client:
        await wait_until(lambda: runtime.sources_done, 10.0)
        response = await client.get("/api/events")
        assert len(response.json()) == runtime.monitor.events.total
        assert response.headers["x-canwatch-truncated"] == "false"
        assert response.headers["x-canwatch-events-dropped"] == "0"
        frames = await client.get("/api/frames", params={"limit": 10_000})
        assert frames.headers["x-canwatch-truncated"] == "false"


def test_a_delta_says_how_many_events_of_a_storm_it_did_not_carry(tmp_path: Path) -> None:
    settings = Settings(record_dir=tmp_path / "rec", frontend_dist=tmp_path / "none")
    runtime = LiveRuntime(settings, [ReplaySource(tmp_path / "unused.log")])
    for n in range(1500):
        runtime.monitor.events.emit(float(n), "can0", "bus_error", "warning", f"storm {n}")
    delta = json.loads(runtime.tick().text(1))
    assert len(delta["events"]) == 1000
    assert delta["events_not_sent"] == 500
    assert delta["events"][0]["seq"] == 501  # the newest 1,000 went
    quiet = json.loads(runtime.tick().text(2))
    assert "events_not_sent" not in quiet  # left out when nothing was held back


def test_analyze_memory_stays_proportional_to_the_events(tmp_path: Path) -> None:
    """A report that keeps every event must not also keep a second list of them (the
    change log only the live server drains)."""
    from canwatch.config import MonitorOptions
    from canwatch.monitor.factory import build_monitor
    from canwatch.pipeline import Pipeline
    from canwatch.sources.readers import open_log

    log = tmp_path / "flapping.log"
    write_flapping_spark(log, outages=200)
    monitor = build_monitor(MonitorOptions())
    monitor.events.track_changes = False  # what cmd_analyze does
    Pipeline(monitor).feed_all(open_log(log))
    assert monitor.events.total == 400
    assert monitor.events.changed == {}
