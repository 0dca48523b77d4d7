"""``GET /api/health``: is the server up, and what are its sources doing."""

from __future__ import annotations

import time

from fastapi import APIRouter, Request

from canwatch import protocol
from canwatch.api.connections import ConnectionGuard
from canwatch.api.deps import RuntimeDep
from canwatch.api.routes.recordings import recording_model
from canwatch.timefmt import iso_utc

router = APIRouter(tags=["health"])


@router.get("/api/health", response_model=protocol.Health)
def health(request: Request, runtime: RuntimeDep) -> protocol.Health:
    active = runtime.recordings.active
    recording = None
    if active is not None:
        info = runtime.recordings.find(active.name)
        if info is not None:
            recording = recording_model(info)
    events, ring = runtime.history_bounds()
    guard: ConnectionGuard | None = getattr(request.app.state, "connection_guard", None)
    connections = None
    if guard is not None:
        connections = protocol.ConnectionCounts(
            open=guard.open,
            limit=guard.cap,
            refused=guard.refused,
            header_too_large=guard.header_too_large,
            timed_out=guard.timed_out,
            stalled=guard.stalled,
        )
    return protocol.Health(
        version=runtime.version,
        spec_revision=runtime.spec.revision,
        uptime_s=round(time.monotonic() - runtime.started_mono, 3),
        t=(now := runtime.log_now()),
        t_utc=iso_utc(now),
        clients=len(runtime.clients),
        frames=runtime.monitor.frames,
        sources=[protocol.Source.model_validate(s) for s in runtime.source_dicts()],
        recording=recording,
        instance=runtime.instance,
        token_required=request.app.state.token is not None,
        events=events,
        frame_ring=ring,
        connections=connections,
        ids_dropped=sum(b.ids_dropped for b in runtime.monitor.buses.values()),
        devices_dropped=runtime.monitor.devices_dropped,
        networktables=(
            protocol.NetworkTablesStatus.model_validate(runtime.nt.describe())
            if runtime.nt is not None
            else None
        ),
    )
