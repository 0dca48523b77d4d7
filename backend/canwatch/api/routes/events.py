"""``GET /api/events?since=&kind=&limit=``: the event history on log time.

``since`` is a log time (seconds, as in ``Event.t``): events strictly after it, so a
script can poll with the ``t`` of the last event it saw. The newest ``limit`` matches
are returned, oldest first.

The body stays a plain list (scripts read it as one); what it leaves out is said in
headers: ``X-Canwatch-Truncated: true`` when this is not every matching event since
the server started (more matched than ``limit``, or the bounded history let events go
that may have matched), ``X-Canwatch-Events-Dropped`` how many events the history let
go in all (``GET /api/health`` has the same counts).
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query, Response

from canwatch import protocol
from canwatch.api.deps import RuntimeDep

router = APIRouter(tags=["events"])


TRUNCATION_HEADERS: dict[str, Any] = {
    "X-Canwatch-Truncated": {
        "description": "true: not every matching item is in the list (the limit, or the "
        "bounded history let some go)",
        "schema": {"type": "string", "enum": ["true", "false"]},
    },
}


@router.get(
    "/api/events",
    response_model=list[protocol.Event],
    responses={
        200: {
            "headers": {
                **TRUNCATION_HEADERS,
                "X-Canwatch-Events-Dropped": {
                    "description": "events the bounded history let go since the start",
                    "schema": {"type": "integer"},
                },
            }
        },
        422: {"model": protocol.ErrorResponse},
    },
)
def events(
    runtime: RuntimeDep,
    response: Response,
    since: Annotated[float | None, Query(allow_inf_nan=False, description="log time, s")] = None,
    kind: Annotated[
        protocol.EventKind | None, Query(description="only events of this kind")
    ] = None,
    limit: Annotated[
        int, Query(ge=1, le=10_000, description="at most this many, the newest")
    ] = 1000,
) -> list[dict[str, Any]]:
    history = runtime.monitor.events
    held = history.sorted_by_time()
    matched = [
        e for e in held if (since is None or e.t > since) and (kind is None or e.kind == kind)
    ]
    dropped = history.dropped
    # a dropped event is older than every held one: it may match only if since is older
    maybe_dropped = dropped > 0 and (since is None or not held or since < held[0].t)
    truncated = len(matched) > limit or maybe_dropped
    response.headers["X-Canwatch-Truncated"] = "true" if truncated else "false"
    response.headers["X-Canwatch-Events-Dropped"] = str(dropped)
    return [e.to_dict() for e in matched[-limit:]]
