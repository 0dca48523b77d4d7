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
  the benchmark made and passed in. Its queue is bounded by bytes (the send buffer),
  about 270 frames as on a CAN socket, where a named datagram socket holds only 11;
- ``$CANWATCH_BENCH_SOCKET_DIR``: a socket bound at ``<dir>/<channel>.sock``.

    CANWATCH_BENCH_SOCKET_DIR=/tmp/x python bench/socketcan_shim.py serve --bus socketcan:can_s0

With ``$CANWATCH_BENCH_PROFILE`` set to a file, the server runs under cProfile (timed on
CPU time, not wall time) and writes the profile there on SIGUSR1.
"""

from __future__ import annotations

import os
import socket
import sys

import can.interfaces.socketcan.socketcan as socketcan

SOCKET_DIR = os.environ.get("CANWATCH_BENCH_SOCKET_DIR", "")
SOCKET_FDS = dict(
    (name, int(fd))
    for name, _, fd in (
        item.partition("=") for item in os.environ.get("CANWATCH_BENCH_SOCKET_FDS", "").split(",")
    )
    if fd
)


def create_socket() -> socket.socket:
    return socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)


def bind_socket(sock: socket.socket, channel: str = "can0") -> None:
    if channel in SOCKET_FDS:
        os.dup2(SOCKET_FDS[channel], sock.fileno())  # the socket becomes the passed one
        return
    sock.bind(os.path.join(SOCKET_DIR, f"{channel}.sock"))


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
