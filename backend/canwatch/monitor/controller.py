"""The CAN controller's state as a bus's error frames tell it, back to error-active when they stop.

SocketCAN reports the controller's state changes in error frames (linux/can/error.h,
see :mod:`canwatch.decode.errors`): ``rx/tx_warning`` (an error counter reached 96),
``rx/tx_passive`` (128: the controller may no longer send active error flags),
bus-off (TEC over 255: it stopped sending), and on newer kernels ``active`` when it
is back under 96. Not every driver sends the way back, and a log or an slcan adapter
may carry the way in only, so a state that nothing confirms decays: after
:data:`QUIET_S` of log time without an error frame the controller is taken as
error-active again (its counters fall by one per good frame, so a quiet bus is a
healthy one). Bus-off does not decay: traffic again or a "restarted" report ends it.

Everything here is on frame timestamps, so a replay at any speed gives the same states
and the same times.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final, Literal

from canwatch.decode.errors import ErrorFrame
from canwatch.timefmt import iso_utc

#: Error-warning or error-passive with no error frame for this long (log time): active.
QUIET_S: Final = 5.0

ControllerStateName = Literal["error-active", "error-warning", "error-passive", "bus-off"]

#: The monitor's coarse bus state (``Bus.state`` on the wire) of each controller state.
BUS_STATE: Final[dict[str, str]] = {
    "error-active": "ok",
    "error-warning": "warning",
    "error-passive": "warning",
    "bus-off": "bus_off",
}

#: What a pit crew should read for each state (ISO 11898-1 fault confinement).
MEANING: Final[dict[str, str]] = {
    "error-active": "healthy",
    "error-warning": "an error counter passed 96: frames are being corrupted or not acknowledged",
    "error-passive": (
        "an error counter passed 127: this controller may only signal errors passively; "
        "check wiring, termination and that another node is powered"
    ),
    "bus-off": "the transmit error counter passed 255: the controller stopped sending",
}


def _from_counters(tec: int | None, rec: int | None) -> ControllerStateName | None:
    if tec is None and rec is None:
        return None
    worst = max(tec or 0, rec or 0)
    if worst >= 128:
        return "error-passive"
    if worst >= 96:
        return "error-warning"
    return "error-active"


@dataclass(slots=True)
class ControllerState:
    """One bus's controller state from its error frames; ``since`` and ``reason`` say
    when and why it last changed (``since`` None: never changed, error-active)."""

    state: ControllerStateName = "error-active"
    since: float | None = None
    reason: str = "no error frames"
    tec: int | None = None
    rec: int | None = None
    last_error_t: float = float("-inf")

    def _set(self, state: ControllerStateName, t: float, reason: str) -> bool:
        self.reason = reason
        if state == self.state:
            return False
        self.state = state
        self.since = t
        return True

    def on_error_frame(self, t: float, info: ErrorFrame, detail: str) -> bool:
        """Take one error frame at log time ``t``; True when the state changed."""
        self.last_error_t = max(self.last_error_t, t)
        if info.tx_errors is not None:
            self.tec, self.rec = info.tx_errors, info.rx_errors
        if info.is_bus_off:
            return self._set("bus-off", t, f"bus-off error frame ({detail})")
        if "restarted" in info.classes:
            return self._set("error-active", t, "controller restarted after bus-off")
        if self.state == "bus-off":
            return False  # only traffic or a restart ends bus-off (see Monitor)
        ctrl = info.controller
        state: ControllerStateName | None = None
        if "rx_passive" in ctrl or "tx_passive" in ctrl:
            state = "error-passive"
        elif "rx_warning" in ctrl or "tx_warning" in ctrl:
            state = "error-warning"
        elif "active" in ctrl:
            state = "error-active"
        counted = _from_counters(info.tx_errors, info.rx_errors)
        if state is None:
            state = counted
        if state is None:
            return False  # a bus error without a state report: counted, state unchanged
        return self._set(state, t, f"error frame: {detail}")

    def traffic(self, t: float) -> bool:
        """A data frame at ``t`` while bus-off: the controller is sending again."""
        if self.state != "bus-off":
            return False
        return self._set("error-active", t, "traffic again after bus-off")

    def advance(self, now: float) -> bool:
        """Decay error-warning / error-passive after QUIET_S without error frames."""
        if self.state not in ("error-warning", "error-passive"):
            return False
        if now - self.last_error_t < QUIET_S:
            return False
        self.tec = self.rec = None  # no longer known: they fell since the last report
        return self._set(
            "error-active", self.last_error_t + QUIET_S, f"no error frames for {QUIET_S:.0f} s"
        )

    def to_dict(self) -> dict[str, object]:
        return {
            "state": self.state,
            "since": self.since,
            "since_utc": iso_utc(self.since),
            "reason": self.reason,
            "meaning": MEANING[self.state],
            "tec": self.tec,
            "rec": self.rec,
            "source": "error_frames",
        }
