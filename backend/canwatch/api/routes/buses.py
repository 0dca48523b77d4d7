"""``GET /api/buses``: per bus frames/s, utilization (now and peak), errors and state.

Each bus also carries ``health``: the OS's CAN controller state and the Driver
Station's four counters for a SocketCAN bus (null elsewhere); see docs/protocol.md.
Polled buses that have sent no frame yet are listed too, so a bus-off bus is seen.
``GET /api/buses/history`` is the last 10 minutes of load windows per bus.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query

from canwatch import protocol
from canwatch.api.deps import RuntimeDep

router = APIRouter(tags=["buses"])


@router.get("/api/buses", response_model=list[protocol.Bus])
def buses(runtime: RuntimeDep) -> list[dict[str, Any]]:
    return runtime.bus_dicts()


@router.get("/api/buses/history", response_model=list[protocol.BusLoadHistory])
def bus_history(
    runtime: RuntimeDep,
    bus: Annotated[
        str | None, Query(max_length=64, description="one bus; all when left out")
    ] = None,
) -> list[dict[str, Any]]:
    """The last 10 minutes of each bus's 1 s load windows (utilization, frames, error
    frames, bus-off), oldest first: what a fresh dashboard's load chart starts from."""
    return runtime.bus_history(bus)
