"""SocketCAN error frames (CAN_ERR_FLAG set; linux/can/error.h).

The class is a bit set in the id; the payload details it::

    id bits : 0x001 tx timeout  0x002 lost arbitration  0x004 controller
              0x008 protocol    0x010 transceiver       0x020 no ack
              0x040 bus-off     0x080 bus error         0x100 restarted
              0x200 error counters valid (TEC/REC in d[6]/d[7])
    d[1]    : controller state (0x01 rx overflow, 0x02 tx overflow, 0x04 rx warning,
              0x08 tx warning, 0x10 rx passive, 0x20 tx passive, 0x40 back to active)
    d[2]/d[3]: protocol violation type / location

python-can's candump reader only flags class 0x80 as an error frame; our readers
check CAN_ERR_FLAG themselves, so every class arrives here.
"""

from __future__ import annotations

from dataclasses import dataclass

ERROR_CLASSES: tuple[tuple[int, str], ...] = (
    (0x001, "tx_timeout"),
    (0x002, "lost_arbitration"),
    (0x004, "controller"),
    (0x008, "protocol"),
    (0x010, "transceiver"),
    (0x020, "no_ack"),
    (0x040, "bus_off"),
    (0x080, "bus_error"),
    (0x100, "restarted"),
)

CONTROLLER_STATES: tuple[tuple[int, str], ...] = (
    (0x01, "rx_overflow"),
    (0x02, "tx_overflow"),
    (0x04, "rx_warning"),
    (0x08, "tx_warning"),
    (0x10, "rx_passive"),
    (0x20, "tx_passive"),
    (0x40, "active"),
)

ERR_BUSOFF = 0x040
ERR_CRTL = 0x004
ERR_CNT = 0x200


@dataclass(frozen=True, slots=True)
class ErrorFrame:
    classes: tuple[str, ...]
    controller: tuple[str, ...]
    tx_errors: int | None
    rx_errors: int | None

    @property
    def is_bus_off(self) -> bool:
        return "bus_off" in self.classes

    def describe(self) -> str:
        parts = list(self.classes) or ["unknown"]
        if self.controller:
            parts.append("(" + ", ".join(self.controller) + ")")
        if self.tx_errors is not None:
            parts.append(f"TEC {self.tx_errors} REC {self.rx_errors}")
        return " ".join(parts)


def decode_error_frame(error_class: int, data: bytes) -> ErrorFrame:
    classes = tuple(name for bit, name in ERROR_CLASSES if error_class & bit)
    controller: tuple[str, ...] = ()
    if error_class & ERR_CRTL and len(data) > 1:
        controller = tuple(name for bit, name in CONTROLLER_STATES if data[1] & bit)
    tec = rec = None
    if error_class & ERR_CNT and len(data) >= 8:
        tec, rec = data[6], data[7]
    return ErrorFrame(classes, controller, tec, rec)
