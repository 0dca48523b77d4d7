"""candump log format (``(1700000000.000000) can0 01011840#B84E0EBC000000FF``).

Writing lives here so the demo writer, the recorder and the exporter share one
formatter; the fast, forgiving reader is in :mod:`canwatch.sources.readers`.
"""

from __future__ import annotations

from canwatch.frame import CAN_ERR_FLAG, Frame


def format_line(frame: Frame) -> str:
    """One candump ``-L`` line for a frame (newline included)."""
    data = frame.data.hex().upper()
    if frame.is_error:
        ident = f"{(frame.arbitration_id | CAN_ERR_FLAG) & 0x3FFFFFFF:08X}"
    elif frame.is_extended:
        ident = f"{frame.arbitration_id:08X}"
    else:
        ident = f"{frame.arbitration_id:03X}"
    if frame.is_fd:
        flags = 0x01 if frame.bitrate_switch else 0x00
        return f"({frame.timestamp:.6f}) {frame.bus} {ident}##{flags:X}{data}\n"
    if frame.is_remote:
        return f"({frame.timestamp:.6f}) {frame.bus} {ident}#R\n"
    return f"({frame.timestamp:.6f}) {frame.bus} {ident}#{data}\n"
