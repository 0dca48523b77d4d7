"""The real ``canwatch serve``, its SocketCAN sockets on AF_UNIX datagram sockets (benchmarks).

This machine's kernel has no AF_CAN, so python-can's SocketCAN bus cannot open
``can_s0``. This launcher swaps the two socket helpers python-can's ``socketcan``
interface calls (``create_socket`` and ``bind_socket``) so that the bus's socket is an
``AF_UNIX`` datagram socket; everything else is the real path a SystemCore runs:
``--bus socketcan:can_s0`` through python-can's ``SocketcanBus``, canwatch's SocketCAN
reader, ``recvmsg`` with the kernel's ``SO_TIMESTAMPNS`` timestamp and the 16-byte
``struct can_frame`` a CAN socket delivers (``footprint_bench.py`` sends exactly those),
then canwatch's whole server. Where the socket comes from:

- ``$CANWATCH_BENCH_SOCKET_FDS=can_s0=5,can_s1=6``: one end of a connected socketpair
  the benchmark made and passed in. Its queue is bounded by bytes, the sender's send
  budget (a named datagram socket holds only 11 frames): the benchmark gives it the
  receive budget a CAN socket of the server would get from the kernel of a SystemCore
  or laptop with the default ``net.core.rmem_max`` (:data:`ROBOT_RMEM_MAX`: the
  server's ``SO_RCVBUF`` capped there, doubled), about 550 frames; the server's socket
  caps its own ``SO_RCVBUF`` the same way, so it reads back what that kernel would say;
- ``$CANWATCH_BENCH_SOCKET_DIR``: a socket bound at ``<dir>/<channel>.sock``.

    CANWATCH_BENCH_SOCKET_DIR=/tmp/x python bench/socketcan_shim.py serve --bus socketcan:can_s0

With ``$CANWATCH_BENCH_PROFILE`` set to a file, the server runs under cProfile (timed on
CPU time, not wall time) and writes the profile there on SIGUSR1. With
``$CANWATCH_BENCH_SLICES`` set to a file, the calls named in ``SLICED`` are timed on their
thread's CPU clock (``time.thread_time``, inclusive, a few hundred ns each) and the sums
are written there as JSON on SIGUSR1: where the main thread's time goes, undistorted.
"""

from __future__ import annotations

import os
import socket
import sys
from typing import Any

import can.interfaces.socketcan.socketcan as socketcan

SOCKET_DIR = os.environ.get("CANWATCH_BENCH_SOCKET_DIR", "")
SOCKET_FDS = dict(
    (name, int(fd))
    for name, _, fd in (
        item.partition("=") for item in os.environ.get("CANWATCH_BENCH_SOCKET_FDS", "").split(",")
    )
    if fd
)


#: net.core.rmem_max of a default Linux kernel: this VM's is 4 MiB, a controller's is
#: likely the default; the SO_RCVBUF the server asks for is capped here (as that kernel
#: caps it) before this kernel doubles it
ROBOT_RMEM_MAX = 212_992


class RobotSocket(socket.socket):
    """An AF_UNIX datagram socket whose SO_RCVBUF is capped as a default kernel caps it."""

    def setsockopt(self, level: int, option: int, value: Any, *rest: Any) -> None:
        if level == socket.SOL_SOCKET and option == socket.SO_RCVBUF and isinstance(value, int):
            value = min(value, ROBOT_RMEM_MAX)
        super().setsockopt(level, option, value, *rest)


def create_socket() -> socket.socket:
    return RobotSocket(socket.AF_UNIX, socket.SOCK_DGRAM)


def bind_socket(sock: socket.socket, channel: str = "can0") -> None:
    if channel in SOCKET_FDS:
        os.dup2(SOCKET_FDS[channel], sock.fileno())  # the socket becomes the passed one
        return
    sock.bind(os.path.join(SOCKET_DIR, f"{channel}.sock"))


#: (module, class or None for a module function, name) timed by $CANWATCH_BENCH_SLICES
SLICED = (
    ("canwatch.live.runtime", "LiveRuntime", "tick"),
    ("canwatch.live.delta", "DeltaBuilder", "build"),
    ("canwatch.live.delta", "DeltaBuilder", "_changed_devices"),
    ("canwatch.live.delta", "DeltaBuilder", "collect_frames"),
    ("canwatch.live.networktables", "NtPublisher", "tick"),
    ("canwatch.pipeline", "Pipeline", "feed"),
    ("canwatch.sources.socketcan", "SocketcanReader", "drain"),
    ("canwatch.sources.netlink", "BusHealthPoller", "poll_once"),
    ("canwatch.api.ws", "WsClient", "on_tick"),
    ("canwatch.live.runtime", "LiveRuntime", "_advance_clocks"),
    ("canwatch.live.runtime", "LiveRuntime", "clocks"),
    ("canwatch.record", "RecordingStore", "tick"),
    ("canwatch.live.delta", "DeltaBuilder", "_changed_buses"),
    ("canwatch.live.delta", "DeltaBuilder", "_changed_match"),
    ("canwatch.live.delta", "DeltaBuilder", "_changed_sources"),
    ("canwatch.sources.bus", "LiveBusSource", "take_queued"),
    ("canwatch.monitor.monitor", "Monitor", "process"),
    ("canwatch.monitor.monitor", "Monitor", "advance"),
    ("canwatch.monitor.monitor", None, "_flush_bits"),
    ("canwatch.monitor.health", "HealthWatch", "frame"),
    ("canwatch.monitor.heartbeat", "HeartbeatWatch", "frame"),
    ("canwatch.monitor.monitor", "Monitor", "_device_frame"),
    ("canwatch.monitor.monitor", "Monitor", "_windows_closed"),
    ("canwatch.live.delta", None, "device_dict"),  # as delta.py calls them
    ("canwatch.live.delta", None, "device_status"),
    ("canwatch.live.delta", None, "device_patch"),
    ("canwatch.protocol", "Delta", "model_validate"),
    ("canwatch.protocol", "Delta", "model_dump_json"),
)


def _slice(path: str) -> None:
    import functools
    import importlib
    import json
    import signal
    import time

    spent: dict[str, list[float]] = {}
    clock = time.thread_time
    for module, cls_name, name in SLICED:
        owner = importlib.import_module(module)
        cls = getattr(owner, cls_name) if cls_name else owner  # None: a module function
        fn = getattr(cls, name)
        key = f"{cls_name or module.rsplit('.', 1)[1]}.{name}"
        acc = spent.setdefault(key, [0.0, 0])

        def wrap(fn: object = fn, acc: list[float] = acc) -> object:
            @functools.wraps(fn)  # type: ignore[arg-type]
            def timed(*args: object, **kwargs: object) -> object:
                t0 = clock()
                try:
                    return fn(*args, **kwargs)  # type: ignore[operator]
                finally:
                    acc[0] += clock() - t0
                    acc[1] += 1

            return timed

        setattr(cls, name, wrap())

    import gc

    started: list[float] = [0.0]
    for gen in range(3):
        spent.setdefault(f"gc.gen{gen}", [0.0, 0])

    def on_gc(phase: str, info: dict[str, int]) -> None:
        if phase == "start":
            started[0] = clock()
        else:
            acc = spent[f"gc.gen{info['generation']}"]
            acc[0] += clock() - started[0]
            acc[1] += 1

    gc.callbacks.append(on_gc)

    def dump(_sig: int, _frame: object) -> None:
        # the handler runs on the main thread: its clock is the loop's whole CPU time
        out = {k: [round(v[0], 6), int(v[1])] for k, v in spent.items()}
        out["main_thread"] = [round(clock(), 6), 0]
        with open(path, "a") as f:
            f.write(json.dumps(out) + "\n")

    signal.signal(signal.SIGUSR1, dump)


def main() -> int:
    if not SOCKET_DIR and not SOCKET_FDS:
        print("socketcan_shim: set CANWATCH_BENCH_SOCKET_FDS or ..._DIR", file=sys.stderr)
        return 2
    socketcan.create_socket = create_socket
    socketcan.bind_socket = bind_socket
    # python-can logs one error per CAN-only socket option AF_UNIX lacks: not news here
    import logging

    logging.getLogger("can.interfaces.socketcan.socketcan").setLevel(logging.CRITICAL)
    from canwatch.cli import main as canwatch_main

    slices_path = os.environ.get("CANWATCH_BENCH_SLICES")
    if slices_path:
        _slice(slices_path)
    profile_path = os.environ.get("CANWATCH_BENCH_PROFILE")
    if profile_path:
        import cProfile
        import signal
        import time

        profiler = cProfile.Profile(time.process_time)

        def dump(_sig: int, _frame: object) -> None:
            profiler.dump_stats(profile_path)

        signal.signal(signal.SIGUSR1, dump)
        profiler.enable()
    return canwatch_main(sys.argv[1:])


if __name__ == "__main__":
    raise SystemExit(main())
