"""One long-running ``ip -batch -`` child that answers bus health's once-a-second read.

Starting ``ip`` costs far more than what it then does: a fork, an exec, the dynamic
linker and libbpf, then one netlink dump (about 2 ms of CPU a poll here with canwatch's
side of the spawn, 0.05 ms in batch mode: BENCHMARKS.md, footprint). In batch mode one
``ip`` reads commands from its stdin and, with ``-json``, writes each command's answer
as one JSON line and flushes it (iproute2's JSON writer flushes when a command's
document ends; 6.1 here, a test holds it). So the bus health poller keeps one child
and writes ``link show`` to it each poll: the same program, the same JSON, the same
parser as a one-shot call, without the start-up.

Bounded like a one-shot call: an answer must come within the timeout and fit
``max_output`` bytes, else the child is killed and the ask fails; the next ask starts a
new child. The caller falls back to a one-shot call for that poll, so a batch that
fails (an ``ip`` that has no batch mode or does not flush, a busybox ``ip``) costs at
most a slower poll, never a reading. The child's stdin is a pipe: if canwatch dies,
``ip`` reads end-of-file and exits with it.
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import logging
import os
import shutil
from collections.abc import Sequence

logger = logging.getLogger(__name__)


def resolve_program(program: str) -> str:
    """``program`` as a path: found on PATH here, once per call. uvloop's spawn tries
    each PATH entry in a process of its own (10 forks a second for ``ip`` on a usual
    PATH; BENCHMARKS.md, footprint). Raises FileNotFoundError."""
    if os.sep in program:
        return program
    found = shutil.which(program)
    if found is None:
        raise FileNotFoundError(errno.ENOENT, "not found on PATH", program)
    return found


class IpBatchError(OSError):
    """The batch child gave no answer: it exited, timed out or printed too much."""


class IpBatch:
    """``argv`` (an ``ip`` with its options, ending in ``-batch -``) kept running;
    :meth:`ask` writes one command and returns its one line of output."""

    def __init__(self, argv: Sequence[str], timeout: float, max_output: int) -> None:
        self.argv = list(argv)
        self.timeout = timeout
        self.max_output = max_output
        self._proc: asyncio.subprocess.Process | None = None
        #: children started (the first, and one after each failure)
        self.started = 0
        #: answers read
        self.answers = 0

    async def _child(self) -> asyncio.subprocess.Process:
        proc = self._proc
        if proc is None or proc.returncode is not None:
            argv = [resolve_program(self.argv[0]), *self.argv[1:]]
            # stderr is not read: an error has no answer line, and the caller's one-shot
            # fallback reports the command's own message
            proc = await asyncio.create_subprocess_exec(
                *argv,
                stdin=asyncio.subprocess.PIPE,
                stdout=asyncio.subprocess.PIPE,
                stderr=asyncio.subprocess.DEVNULL,
                limit=self.max_output,
            )
            self._proc = proc
            self.started += 1
        return proc

    async def ask(self, command: str) -> str:
        """The answer to ``command`` (one line, without its newline). Raises
        FileNotFoundError (no such program) or IpBatchError; the child is then gone."""
        proc = await self._child()
        assert proc.stdin is not None and proc.stdout is not None
        try:
            async with asyncio.timeout(self.timeout):
                proc.stdin.write(command.encode() + b"\n")
                await proc.stdin.drain()
                line = await proc.stdout.readline()
        except TimeoutError:
            await self.close()
            raise IpBatchError(f"ip -batch gave no answer within {self.timeout:g} s") from None
        except ValueError:  # the line is longer than the stream's limit
            await self.close()
            raise IpBatchError(f"ip -batch printed more than {self.max_output} bytes") from None
        except (ConnectionError, BrokenPipeError) as exc:
            await self.close()
            raise IpBatchError(f"ip -batch exited: {exc}") from None
        except BaseException:  # cancelled mid-answer: the next answer would be this one's
            await self.close()
            raise
        if not line.endswith(b"\n"):  # end of file: the child exited
            await self.close()
            raise IpBatchError("ip -batch exited")
        self.answers += 1
        return line[:-1].decode("utf-8", "replace")

    async def close(self) -> None:
        """Stop the child (a kill: it holds nothing to finish) and reap it."""
        proc, self._proc = self._proc, None
        if proc is None:
            return
        if proc.returncode is None:
            with contextlib.suppress(ProcessLookupError):
                proc.kill()
        with contextlib.suppress(Exception):
            await asyncio.shield(proc.wait())
