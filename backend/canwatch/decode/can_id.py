"""FRC arbitration id fields.

The 29-bit extended id of every FRC device frame::

     28    24 23          16 15        10 9      6 5        0
    +--------+--------------+------------+--------+----------+
    | type 5 | manufacturer | api class 6| index 4| device 6 |
    +--------+--------------+------------+--------+----------+
                             \\_______ api id 10 ______/

    device_type = id >> 24 & 0x1F     manufacturer = id >> 16 & 0xFF
    api_id      = id >> 6 & 0x3FF     api_class = api_id >> 4
    api_index   = api_id & 0xF        device_number = id & 0x3F

Type 0 is not a device: with manufacturer 0 it is a global broadcast (class 0,
index = broadcast number); with another manufacturer it is that vendor's own
broadcast (e.g. Redux 0x000E0000). Standard 11-bit ids are outside the FRC scheme.
"""

from __future__ import annotations

from enum import StrEnum
from typing import NamedTuple

from canwatch.spec import SpecTables


class IdKind(StrEnum):
    DEVICE = "device"  # an addressed FRC device (type 1-31)
    BROADCAST = "broadcast"  # type 0, manufacturer 0: global broadcast
    VENDOR_BROADCAST = "vendor_broadcast"  # type 0, manufacturer != 0
    STANDARD = "standard"  # 11-bit id: not FRC addressed


class FrcId(NamedTuple):
    device_type: int
    manufacturer: int
    api_class: int
    api_index: int
    device_number: int
    api_id: int


def decode_id(arbitration_id: int) -> FrcId:
    """Split a 29-bit id into its FRC fields (no validation: every id decodes)."""
    api_id = (arbitration_id >> 6) & 0x3FF
    return FrcId(
        (arbitration_id >> 24) & 0x1F,
        (arbitration_id >> 16) & 0xFF,
        api_id >> 4,
        api_id & 0xF,
        arbitration_id & 0x3F,
        api_id,
    )


def encode_id(
    device_type: int, manufacturer: int, api_class: int, api_index: int, device_number: int
) -> int:
    """Build a 29-bit id from its fields (used by the demo robot)."""
    for name, value, bits in (
        ("device_type", device_type, 5),
        ("manufacturer", manufacturer, 8),
        ("api_class", api_class, 6),
        ("api_index", api_index, 4),
        ("device_number", device_number, 6),
    ):
        if not 0 <= value < (1 << bits):
            raise ValueError(f"{name} {value} does not fit in {bits} bits")
    return device_type << 24 | manufacturer << 16 | api_class << 10 | api_index << 6 | device_number


def id_kind(arbitration_id: int, is_extended: bool) -> IdKind:
    if not is_extended:
        return IdKind.STANDARD
    if (arbitration_id >> 24) & 0x1F:
        return IdKind.DEVICE
    if (arbitration_id >> 16) & 0xFF:
        return IdKind.VENDOR_BROADCAST
    return IdKind.BROADCAST


def is_nonconforming(fields: FrcId, spec: SpecTables) -> bool:
    """Reserved device type or reserved manufacturer: not an issued FRC id."""
    return (
        fields.device_type in spec.device_type_reserved
        or fields.manufacturer in spec.manufacturer_reserved
    )


def describe_id(arbitration_id: int, is_extended: bool, spec: SpecTables) -> dict[str, object]:
    """All id fields with names, for reports and the frame view."""
    kind = id_kind(arbitration_id, is_extended)
    if kind is IdKind.STANDARD:
        return {"kind": kind.value, "arbitration_id": arbitration_id}
    f = decode_id(arbitration_id)
    out: dict[str, object] = {
        "kind": kind.value,
        "arbitration_id": arbitration_id,
        "device_type": f.device_type,
        "device_type_name": spec.device_type_name(f.device_type),
        "manufacturer": f.manufacturer,
        "manufacturer_name": spec.manufacturer_name(f.manufacturer),
        "api_id": f.api_id,
        "api_class": f.api_class,
        "api_index": f.api_index,
        "device_number": f.device_number,
    }
    if kind is IdKind.BROADCAST:
        out["broadcast_name"] = (
            spec.broadcast_name(f.api_index)
            if f.api_class == 0
            else f"Reserved (class {f.api_class})"
        )
    return out
