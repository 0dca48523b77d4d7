"""``GET /api/matches`` and ``GET /api/matches/{id}``: the matches the heartbeat cut since
start-up (the current one live), each told as a story: verdict, problems, devices,
minimum battery voltage, peak bus load, error frames, root-cause hints; and
``GET /api/faults``: each device's health chips (the match story's source)."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Path, status

from canwatch import protocol
from canwatch.api.deps import RuntimeDep

router = APIRouter(tags=["matches"])


@router.get("/api/faults", response_model=list[protocol.DeviceHealth], tags=["devices"])
def faults(runtime: RuntimeDep) -> list[dict[str, Any]]:
    """Each device's health in plain words: active faults, sticky faults since its last
    power-up, resets and firmware (devices with nothing to say are left out)."""
    return runtime.device_health()


@router.get("/api/matches", response_model=list[protocol.MatchReport])
def matches(runtime: RuntimeDep) -> list[dict[str, Any]]:
    return runtime.match_reports()


@router.get(
    "/api/matches/{match_id}",
    response_model=protocol.MatchReport,
    responses={404: {"model": protocol.ErrorResponse}, 422: {"model": protocol.ErrorResponse}},
)
def one_match(
    runtime: RuntimeDep, match_id: Annotated[int, Path(ge=1, description="the match's id")]
) -> dict[str, Any]:
    for m in runtime.match_reports():
        if m["match_id"] == match_id:
            return m
    raise HTTPException(status.HTTP_404_NOT_FOUND, f"no match {match_id}")
