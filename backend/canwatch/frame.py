"""The one value that crosses the source -> decode boundary: a received CAN frame."""

from __future__ import annotations

from dataclasses import dataclass

CAN_EFF_FLAG = 0x80000000
CAN_RTR_FLAG = 0x40000000
CAN_ERR_FLAG = 0x20000000
CAN_EFF_MASK = 0x1FFFFFFF
CAN_SFF_MASK = 0x7FF


@dataclass(slots=True)
class Frame:
    """A frame as received on one bus; ``timestamp`` is log/adapter time in seconds.

    ``arbitration_id`` has no flag bits; for error frames it holds the SocketCAN error
    class bits (0x04 controller, 0x40 bus-off, 0x80 bus error, ...).
    """

    timestamp: float
    bus: str
    arbitration_id: int
    data: bytes
    is_extended: bool = True
    is_error: bool = False
    is_remote: bool = False
    is_fd: bool = False
    bitrate_switch: bool = False
    dlc: int = -1  # -1: len(data)

    def __post_init__(self) -> None:
        if self.dlc < 0:
            self.dlc = len(self.data)
