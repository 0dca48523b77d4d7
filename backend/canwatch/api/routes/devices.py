"""``GET /api/devices`` (filtered list) and ``GET /api/devices/{bus}/{type}/{mfr}/{number}``.

Roster devices never heard are listed with status ``missing``. ``manufacturer`` and
``device_type`` filters take the number or a name (``5``, ``REV``, ``rev robotics``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Path, Query, status

from canwatch import protocol
from canwatch.api.deps import RuntimeDep

router = APIRouter(tags=["devices"])

NOT_FOUND: dict[int | str, dict[str, Any]] = {
    404: {"model": protocol.ErrorResponse},
    422: {"model": protocol.ErrorResponse},
}


def resolve_code(
    text: str, names: Sequence[str], what: str, aliases: dict[int, tuple[str, ...]]
) -> int:
    """A number (decimal or 0x hex) or a unique case-insensitive name / alias / prefix."""
    value = text.strip()
    try:
        code = int(value, 16) if value.lower().startswith("0x") else int(value)
    except ValueError:
        code = None
    if code is not None:
        if not 0 <= code < len(names):
            raise HTTPException(
                status.HTTP_422_UNPROCESSABLE_CONTENT,
                f"{what} must be 0..{len(names) - 1}, got {code}",
            )
        return code
    wanted = value.lower()
    labels = {i: [n.lower(), *(a.lower() for a in aliases.get(i, ()))] for i, n in enumerate(names)}
    exact = [i for i, ls in labels.items() if wanted in ls]
    if len(exact) == 1:
        return exact[0]
    prefix = [i for i, ls in labels.items() if any(label.startswith(wanted) for label in ls)]
    prefix = [i for i in prefix if not names[i].startswith("Reserved")]
    if wanted and len(prefix) == 1:
        return prefix[0]
    if len(prefix) > 1:
        choices = ", ".join(names[i] for i in prefix[:6])
        raise HTTPException(
            status.HTTP_422_UNPROCESSABLE_CONTENT, f"{what} {text!r} is ambiguous: {choices}"
        )
    raise HTTPException(
        status.HTTP_422_UNPROCESSABLE_CONTENT, f"unknown {what} {text!r}: give a number or a name"
    )


@router.get("/api/devices", response_model=list[protocol.Device], responses=NOT_FOUND)
def list_devices(
    runtime: RuntimeDep,
    bus: Annotated[
        str | None, Query(max_length=64, description="only this bus, e.g. can_s0")
    ] = None,
    manufacturer: Annotated[str | None, Query(max_length=64, description="number or name")] = None,
    device_type: Annotated[str | None, Query(max_length=64, description="number or name")] = None,
    status_: Annotated[
        protocol.DeviceStatus | None,
        Query(alias="status", description="only devices in this status"),
    ] = None,
) -> list[dict[str, Any]]:
    spec = runtime.spec
    mfr = (
        resolve_code(
            manufacturer, spec.manufacturer_names, "manufacturer", dict(spec.manufacturer_aliases)
        )
        if manufacturer is not None
        else None
    )
    dtype = (
        resolve_code(device_type, spec.device_type_names, "device type", {})
        if device_type is not None
        else None
    )
    return [
        d
        for d in runtime.device_dicts()
        if (bus is None or d["bus"] == bus)
        and (mfr is None or d["manufacturer"] == mfr)
        and (dtype is None or d["device_type"] == dtype)
        and (status_ is None or d["status"] == status_)
    ]


@router.get(
    "/api/devices/{bus}/{device_type}/{manufacturer}/{device_number}",
    response_model=protocol.Device,
    responses=NOT_FOUND,
)
def get_device(
    runtime: RuntimeDep,
    bus: Annotated[str, Path(max_length=64, description="the bus, e.g. can_s0")],
    device_type: Annotated[int, Path(ge=0, le=31, description="FRC device type, 0-31")],
    manufacturer: Annotated[int, Path(ge=0, le=255, description="FRC manufacturer id, 0-255")],
    device_number: Annotated[int, Path(ge=0, le=63, description="the CAN id set on it, 0-63")],
) -> dict[str, Any]:
    key = f"{bus}/{device_type}/{manufacturer}/{device_number}"
    device = runtime.device_by_key(key)
    if device is None:
        raise HTTPException(
            status.HTTP_404_NOT_FOUND,
            f"no device {key}: not heard on the bus and not in the roster",
        )
    return device
