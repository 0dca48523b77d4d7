"""Frame generation: stream grids, CAN arbitration timing, :class:`DemoRobot` and the live
:class:`DemoSource`.

Everything is generated on LOG time (microsecond offsets from ``start_time``), never on
the wall clock, and all randomness comes from one ``random.Random(seed)``: the same seed
gives the same frames, and a shorter log is an exact prefix of a longer one.

Timing: each frame's nominal time is on its stream's grid (random per-device phase);
its timestamp is the start of transmission: a frame waits while its bus is busy and,
when several wait, the lowest id wins (CAN arbitration). So timestamps lag the grid by
a few hundred microseconds at most (the 4 ms error burst on can_s1 excepted). Error
frames are made by the receiving controller, so they take no bus time.

Faults come from :data:`~canwatch.sources.demo.script.DEMO_FAULTS`: a ``device_silent``
fault silences every stream of its device, a ``heartbeat_gap`` the heartbeat of its bus
(which then goes out exactly at the window's end), and an ``error_frames`` fault adds
its error frames, the first keeping the bus busy until the fault's end.
"""

from __future__ import annotations

import asyncio
import heapq
import math
import random
import time
from collections.abc import AsyncIterator, Iterator, Sequence
from pathlib import Path

from canwatch.candump import format_line
from canwatch.frame import Frame
from canwatch.sources.base import FrameSource
from canwatch.sources.demo.devices import BUSES, DEMO_DEVICES, DemoDevice
from canwatch.sources.demo.payloads import Builder, Payloads, constant
from canwatch.sources.demo.physics import SIM_DT_US, Physics
from canwatch.sources.demo.script import (
    CYCLE_US,
    DEFAULT_START_TIME,
    DEMO_FAULTS,
    US,
    DemoFault,
)


def _frame_bits(dlc: int) -> int:
    """Bits on the wire for an extended data frame: 67 + 8 n plus typical stuffing."""
    return 67 + 8 * dlc + (54 + 8 * dlc) // 10


def _silences(device: DemoDevice, faults: Sequence[DemoFault]) -> tuple[tuple[int, int], ...]:
    """The device's silent windows (open, cycle offsets in us) from the fault table."""
    out = []
    for f in faults:
        if (f.kind in ("device_silent", "device_reboot") and f.device == device.key) or (
            f.kind == "heartbeat_gap" and device.family == "heartbeat" and f.bus == device.bus
        ):
            out.append((int(f.start_s * US), int(f.end_s * US)))
    return tuple(out)


class _Stream:
    """One periodic frame: its grid, its builder and the windows where it is silent."""

    __slots__ = (
        "arbitration_id",
        "blocks_us",
        "build",
        "bus",
        "bus_index",
        "is_error",
        "nominal",
        "on_wire",
        "period",
        "phase",
        "resume_exact",
        "silences",
        "wire_us",
    )

    def __init__(
        self,
        bus: str,
        arbitration_id: int,
        period_us: int,
        phase_us: int,
        build: Builder,
        dlc: int,
        *,
        silences: tuple[tuple[int, int], ...] = (),
        resume_exact: bool = False,
        is_error: bool = False,
        blocks_us: int = 0,
    ) -> None:
        self.bus = bus
        self.bus_index = BUSES.index(bus)
        self.arbitration_id = arbitration_id
        self.period = period_us
        self.phase = phase_us
        self.nominal = phase_us
        self.build = build
        self.silences = silences  # open (start, end) cycle-offset windows, us
        self.resume_exact = resume_exact  # send one frame exactly at a window's end
        self.is_error = is_error
        self.on_wire = not is_error  # error frames are made by the receiver, no bus time
        self.wire_us = _frame_bits(dlc)  # 1 bit = 1 us at 1 Mbit/s
        self.blocks_us = blocks_us

    def advance(self) -> None:
        """Move ``nominal`` to the next grid point, skipping silent windows."""
        prev = self.nominal
        nxt = self.phase + ((prev - self.phase) // self.period + 1) * self.period
        if self.silences:
            base = nxt - nxt % CYCLE_US
            ct = nxt - base
            for start, end in self.silences:
                if start < ct < end:
                    if self.resume_exact:
                        nxt = base + end
                    else:
                        k = -((self.phase - base - end) // self.period)  # ceil
                        nxt = self.phase + k * self.period
                    break
        self.nominal = nxt


class _Run:
    """The mutable state of one generation pass (so every ``frames()`` call starts afresh)."""

    def __init__(self, seed: int, start_time: float) -> None:
        # The order of the RNG's draws is part of the output: physics, then per device
        # its serial and its streams' phases, then the frames as they are built.
        rng = random.Random(seed)
        self.start_time = start_time
        self.phys = Physics(rng)
        payloads = Payloads(self.phys, rng, start_time)
        self.streams: list[_Stream] = []
        for device in DEMO_DEVICES:
            uid = rng.getrandbits(32)
            silences = _silences(device, DEMO_FAULTS)
            for spec in device.streams:
                period = spec.period_ms * 1000
                # Heartbeats sit on the 20 ms grid at cycle offset 0 so the match phase
                # boundaries fall exactly on a heartbeat; devices power up at random
                # moments, so their grids have random phases.
                phase = 0 if device.family == "heartbeat" else rng.randrange(period)
                self.streams.append(
                    _Stream(
                        device.bus,
                        device.arbitration_id(spec.api_id),
                        period,
                        phase,
                        payloads.builder(device, spec, uid),
                        spec.dlc,
                        silences=silences,
                        # a late heartbeat goes out as soon as the loop recovers
                        resume_exact=bool(silences) and device.family == "heartbeat",
                    )
                )
        for fault in DEMO_FAULTS:
            for i, err in enumerate(fault.error_frames):
                self.streams.append(
                    _Stream(
                        fault.bus,
                        err.arbitration_id,
                        CYCLE_US,
                        round(err.at_s * US),
                        constant(err.data),
                        len(err.data),
                        is_error=True,
                        # retransmissions keep the bus busy for the fault's window
                        blocks_us=round((fault.end_s - fault.start_s) * US) if i == 0 else 0,
                    )
                )

    def frames(self, end_us: float) -> Iterator[Frame]:
        # The hot loop: locals only, one heap entry per stream keyed (ready time, id).
        streams = self.streams
        heap = [(s.nominal, s.arbitration_id, i) for i, s in enumerate(streams)]
        heapq.heapify(heap)
        bus_free = [0, 0]
        start = self.start_time
        step = self.phys.step
        next_tick = 0
        replace = heapq.heapreplace
        while True:  # one entry per stream, so the heap never empties
            t, arb, i = heap[0]
            if t >= end_us:
                return
            s = streams[i]
            if s.on_wire:
                b = s.bus_index
                if bus_free[b] > t:
                    # Bus busy: wait; at the same instant the lowest id wins (arbitration).
                    replace(heap, (bus_free[b], arb, i))
                    continue
                bus_free[b] = t + s.wire_us
            elif s.blocks_us:
                b = s.bus_index
                bus_free[b] = max(bus_free[b], t + s.blocks_us)
            nominal = s.nominal
            while nominal >= next_tick:
                step(next_tick)
                next_tick += SIM_DT_US
            data = s.build(nominal)
            if s.silences or s.resume_exact:
                s.advance()
            else:
                s.nominal = nominal + s.period  # on its grid: the common, fast case
            replace(heap, (s.nominal, arb, i))
            # Positional arguments: measurably faster than keywords at ~3,300 frames/s.
            yield Frame(
                start + t / US, s.bus, arb, data, True, s.is_error, False, False, False, len(data)
            )


# ---------------------------------------------------------------------------- public API


class DemoRobot:
    """A deterministic simulated robot; ``script.py`` has the schedule."""

    def __init__(self, seed: int = 1, start_time: float = DEFAULT_START_TIME) -> None:
        self.seed = seed
        self.start_time = start_time

    def frames(self, duration_s: float) -> Iterator[Frame]:
        """Frames with log offsets in [0, duration_s), timestamps non-decreasing.

        ``duration_s`` may be ``math.inf`` (the cycle repeats forever). Each call starts
        from log offset 0, so two calls give the same frames.
        """
        if duration_s < 0 or math.isnan(duration_s):
            raise ValueError(f"duration_s must be >= 0, not {duration_s}")
        end_us = math.inf if math.isinf(duration_s) else round(duration_s * US)
        return _Run(self.seed, self.start_time).frames(end_us)


def write_demo_log(path: Path, duration_s: float, seed: int = 1) -> int:
    """Write ``duration_s`` of the demo robot as a candump ``.log``; returns the frame count."""
    count = 0
    chunk: list[str] = []
    with path.open("w", encoding="ascii", newline="\n") as f:
        for frame in DemoRobot(seed).frames(duration_s):
            chunk.append(format_line(frame))
            if len(chunk) >= 8192:
                f.writelines(chunk)
                count += len(chunk)
                chunk.clear()
        f.writelines(chunk)
        count += len(chunk)
    return count


class DemoSource(FrameSource):
    """The demo robot, live: paced on ``time.monotonic``, infinite, real-clock timestamps.

    Timestamps are ``time.time()`` taken once at start plus the log offset, so the UI
    shows the real clock while generation stays on log offsets. ``speed`` scales log
    time against wall time (2.0 = twice as fast). Every ``tick_s`` the frames that are
    due are yielded as one batch.
    """

    kind = "demo"

    def __init__(
        self,
        name: str = "demo",
        *,
        seed: int = 1,
        speed: float = 1.0,
        tick_s: float = 0.02,
        max_batch: int = 20_000,
    ) -> None:
        super().__init__(name)
        if not speed > 0 or math.isinf(speed):
            raise ValueError(f"speed must be a positive finite number, not {speed}")
        if not tick_s > 0:
            raise ValueError(f"tick_s must be > 0, not {tick_s}")
        self.seed = seed
        self.speed = speed
        self.tick_s = tick_s
        self.max_batch = max_batch  # after a stall, catch up in slices, not one huge batch

    def details(self) -> dict[str, object]:
        return {"type": "demo", "speed": self.speed}

    async def _stream(self) -> AsyncIterator[Sequence[Frame]]:
        start_wall = time.time()
        robot = DemoRobot(self.seed, start_time=start_wall)
        frames = robot.frames(math.inf)
        pending = next(frames)
        t0 = time.monotonic()
        while True:
            due = start_wall + (time.monotonic() - t0) * self.speed
            batch: list[Frame] = []
            while pending.timestamp <= due and len(batch) < self.max_batch:
                batch.append(pending)
                pending = next(frames)
            yield batch
            if len(batch) >= self.max_batch:
                await asyncio.sleep(0)  # still behind: let others run, then continue
            else:
                await asyncio.sleep(self.tick_s)
