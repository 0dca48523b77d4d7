"""``GET /api/frames?bus=&id=&limit=``: the most recent raw frames (a bounded ring).

``id`` is the arbitration id without flag bits, as hex (``0x2051840``) or decimal.
Headers say what the list leaves out: ``X-Canwatch-Truncated: true`` when more frames
matched than ``limit`` or the ring let frames go, ``X-Canwatch-Frames-Dropped`` how
many frames went through the ring and are no longer in it.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Query, Response, status

from canwatch import protocol
from canwatch.api.deps import RuntimeDep
from canwatch.api.routes.events import TRUNCATION_HEADERS
from canwatch.frame import CAN_EFF_MASK
from canwatch.report import raw_frame_dict

router = APIRouter(tags=["frames"])


def parse_arbitration_id(text: str) -> int:
    value = text.strip().lower()
    try:
        arb = int(value[2:], 16) if value.startswith("0x") else int(value, 10)
    except ValueError:
        raise HTTPException(
            status.HTTP_422_UNPROCESSABLE_CONTENT,
            f"id must be hex (0x1A2B) or decimal, got {text!r}",
        ) from None
    if not 0 <= arb <= CAN_EFF_MASK:
        raise HTTPException(
            status.HTTP_422_UNPROCESSABLE_CONTENT, f"id out of range 0..0x1FFFFFFF: {text!r}"
        )
    return arb


@router.get(
    "/api/frames",
    response_model=list[protocol.RawFrame],
    responses={
        200: {
            "headers": {
                **TRUNCATION_HEADERS,
                "X-Canwatch-Frames-Dropped": {
                    "description": "frames the ring let go since the start",
                    "schema": {"type": "integer"},
                },
            }
        },
        422: {"model": protocol.ErrorResponse},
    },
)
def frames(
    runtime: RuntimeDep,
    response: Response,
    bus: Annotated[
        str | None, Query(max_length=64, description="only this bus, e.g. can_s0")
    ] = None,
    id: Annotated[str | None, Query(max_length=16, description="hex 0x... or decimal")] = None,
    limit: Annotated[
        int, Query(ge=1, le=10_000, description="at most this many, the newest")
    ] = 100,
) -> list[dict[str, Any]]:
    arb = parse_arbitration_id(id) if id is not None else None
    # one more than asked: whether more matched is then known without a second pass
    found = runtime.recent_frames(bus, arb, limit + 1)
    _, ring = runtime.history_bounds()
    truncated = len(found) > limit or ring.dropped > 0
    response.headers["X-Canwatch-Truncated"] = "true" if truncated else "false"
    response.headers["X-Canwatch-Frames-Dropped"] = str(ring.dropped)
    return [raw_frame_dict(f) for f in found[-limit:]]
