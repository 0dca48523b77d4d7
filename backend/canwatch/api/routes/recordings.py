"""``/api/recordings``: record every bus to a candump .log in the record directory.

``POST`` starts (the name comes from the heartbeat or the clock, never the client),
``DELETE`` stops, ``GET`` lists, ``GET /{name}`` downloads a listed file. Starting and
stopping need the control permission (see :mod:`canwatch.api.deps`).

``GET /{name}/export?to=wpilog|csv|log|asc|blf`` converts a finished recording with
:func:`canwatch.export.export_log`, the code path of ``canwatch export``, and a monitor
built from the server's own settings (roster, offline_after, bitrates, load threshold,
spec dirs, DBC), so the file is what ``canwatch export`` would write with the same
options. The format is a query parameter, like the CLI's ``--to``: one operation with an
enum in OpenAPI, a 422 for anything else. ``GET /formats`` lists the formats.

CPU: a conversion is pure Python (a 3-minute match of 600,000 frames takes 6-15 s on
a laptop core), run in a worker thread so the event loop keeps ingesting and sending
deltas; at most :data:`MAX_EXPORTS` run at once, the next gets 503 with
``Retry-After``. Each one writes to a private temporary folder off the recordings
disk (``export_temp_dir``, default the system's temp folder), and the slot is held
until the response ends: sent, the client gone, or aborted by the server's write
stall timeout because nobody reads it. So at most one converted file exists at any
time, however many responses are left unread. A client that hangs up while its
export converts stops the conversion at the next batch of frames. Nothing is cached,
so nothing goes stale.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import importlib.util
import os
import shutil
import tempfile
import threading
import zipfile
from dataclasses import dataclass
from pathlib import Path as FsPath
from typing import Annotated, Any, Final

from fastapi import APIRouter, FastAPI, HTTPException, Path, Query, Request, status
from fastapi.responses import FileResponse, Response
from pydantic import BaseModel, ConfigDict, Field
from starlette.types import Receive, Scope, Send

from canwatch import protocol
from canwatch.api.deps import ControlDep, RuntimeDep, SettingsDep
from canwatch.config import ConfigError, Settings
from canwatch.export import (
    EXPORT_FORMATS,
    ExportError,
    ExportFormat,
    ExportStats,
    default_output,
    export_log,
)
from canwatch.monitor.factory import build_monitor
from canwatch.record import Recorder, RecordingError, RecordingInfo

router = APIRouter(tags=["recordings"])

ERRORS: dict[int | str, dict[str, Any]] = {
    401: {"model": protocol.ErrorResponse},
    403: {"model": protocol.ErrorResponse},
    409: {"model": protocol.ErrorResponse},
    503: {"model": protocol.ErrorResponse},
}


def recording_model(info: RecordingInfo) -> protocol.Recording:
    return protocol.Recording(
        name=info.name, size=info.size, frames=info.frames, active=info.active, error=info.error
    )


def _model_of(runtime_recorder: Recorder, info: RecordingInfo | None) -> protocol.Recording:
    if info is not None:
        return recording_model(info)
    return protocol.Recording(
        name=runtime_recorder.name,
        size=runtime_recorder.bytes_written,
        frames=runtime_recorder.frames,
        active=runtime_recorder.active,
        error=runtime_recorder.error,
    )


@router.get("/api/recordings", response_model=list[protocol.Recording])
def list_recordings(runtime: RuntimeDep) -> list[protocol.Recording]:
    return [recording_model(i) for i in runtime.recordings.list()]


@router.post(
    "/api/recordings",
    response_model=protocol.Recording,
    status_code=status.HTTP_201_CREATED,
    dependencies=[ControlDep],
    responses=ERRORS,
)
def start_recording(runtime: RuntimeDep) -> protocol.Recording:
    try:
        recorder = runtime.recording.start()
    except RecordingError as exc:
        code = (
            status.HTTP_409_CONFLICT
            if runtime.recordings.recording
            else status.HTTP_503_SERVICE_UNAVAILABLE
        )
        raise HTTPException(code, str(exc)) from None
    return _model_of(recorder, runtime.recordings.find(recorder.name))


@router.delete(
    "/api/recordings",
    response_model=protocol.Recording,
    dependencies=[ControlDep],
    responses=ERRORS,
)
def stop_recording(runtime: RuntimeDep) -> protocol.Recording:
    recorder = runtime.recording.stop()
    if recorder is None:
        raise HTTPException(status.HTTP_409_CONFLICT, "not recording")
    return _model_of(recorder, runtime.recordings.find(recorder.name))


# ---------------------------------------------------------------- exports
#: Conversions at once. One: the export is GIL-bound Python, so a second thread would
#: not finish sooner, it would only take more turns from the event loop (ingestion and
#: deltas). A phone tapping "export" repeatedly gets 503, not a second conversion.
MAX_EXPORTS: Final = 1
RETRY_AFTER_S: Final = 5
TEMP_PREFIX: Final = ".canwatch-export-"  # never listed: recordings start alphanumeric


class ExportFormatInfo(BaseModel):
    """One format ``GET /api/recordings/{name}/export?to=`` offers."""

    model_config = ConfigDict(extra="forbid")

    format: ExportFormat = Field(description="the value of ?to=, as canwatch export --to")
    suffix: str = Field(description="end of the downloaded file's name, e.g. .wpilog")
    media_type: str = Field(description="the download's Content-Type")
    description: str = Field(description="what the format is and what reads it, in words")
    available: bool = Field(description="false when the server lacks what the format needs")


@dataclass(frozen=True, slots=True)
class _Download:
    suffix: str
    media_type: str
    description: str


DOWNLOADS: Final[dict[str, _Download]] = {
    "wpilog": _Download(
        ".wpilog",
        "application/octet-stream",
        "WPILib data log for AdvantageScope: heartbeat and mode, device online state and "
        "rates, decoded signals, events",
    ),
    "csv": _Download(
        ".csv.zip",
        "application/zip",
        "zip of NAME.csv (heartbeat samples) and the CSVs beside it: NAME_signals.csv "
        "(decoded signal changes), NAME_events.csv, NAME_periodic.csv, as canwatch export "
        "--to csv writes them",
    ),
    "log": _Download(
        "_export.log", "text/plain; charset=ascii", "candump -L log (canplayer, SavvyCAN)"
    ),
    "asc": _Download(".asc", "text/plain; charset=utf-8", "Vector ASC (CANalyzer, SavvyCAN)"),
    "blf": _Download(".blf", "application/octet-stream", "Vector BLF (CANalyzer, PlotJuggler)"),
}
assert set(DOWNLOADS) == set(EXPORT_FORMATS)


@functools.cache
def format_available(fmt: str) -> bool:
    # robotpy-wpiutil is optional (export.py imports it by name): say so up front
    return fmt != "wpilog" or importlib.util.find_spec("wpiutil") is not None


@router.get("/api/recordings/formats", response_model=list[ExportFormatInfo])
def export_formats() -> list[ExportFormatInfo]:
    """The formats a finished recording can be exported to (``.../export?to=``)."""
    return [
        ExportFormatInfo(
            format=fmt,  # type: ignore[arg-type]
            suffix=d.suffix,
            media_type=d.media_type,
            description=d.description,
            available=format_available(fmt),
        )
        for fmt, d in DOWNLOADS.items()
    ]


@router.get(
    "/api/recordings/{name}",
    response_class=FileResponse,
    responses={200: {"content": {"text/plain": {}}}, 404: {"model": protocol.ErrorResponse}},
)
def download_recording(
    runtime: RuntimeDep,
    name: Annotated[
        str, Path(min_length=1, max_length=255, description="file name in the recordings folder")
    ],
) -> FileResponse:
    # looked up in the listing, never joined onto the directory as given
    info = runtime.recordings.find(name)
    if info is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no recording named {name!r}")
    return FileResponse(info.path, media_type="text/plain; charset=ascii", filename=info.name)


class ExportSlots:
    """Conversions in progress, counted on the event loop (no lock needed)."""

    def __init__(self, limit: int = MAX_EXPORTS) -> None:
        self.limit = limit
        self.busy = 0

    def try_acquire(self) -> bool:
        if self.busy >= self.limit:
            return False
        self.busy += 1
        return True

    def release(self) -> None:
        self.busy = max(0, self.busy - 1)


def export_slots_of(app: FastAPI) -> ExportSlots:
    """The app's slots, made at its first export (a test may set its own first)."""
    slots: ExportSlots | None = getattr(app.state, "export_slots", None)
    if slots is None:
        slots = app.state.export_slots = ExportSlots()
    return slots


@dataclass(frozen=True, slots=True)
class Converted:
    workdir: FsPath  # removed once the response is sent
    path: FsPath
    filename: str
    stats: ExportStats


def _workdir(settings: Settings) -> FsPath:
    """A private folder for one conversion, off the recordings disk: an export that
    fills its disk must not end the recording of the next match."""
    where = settings.export_temp_dir
    return FsPath(tempfile.mkdtemp(prefix=TEMP_PREFIX, dir=None if where is None else where))


def convert(
    src: FsPath, fmt: ExportFormat, settings: Settings, cancel: threading.Event | None = None
) -> Converted:
    """Worker thread: ``canwatch export SRC --to FMT`` with the server's monitor options."""
    workdir = _workdir(settings)
    try:
        out = workdir / default_output(src, fmt).name
        monitor = build_monitor(settings)
        stats = export_log(
            src, fmt, out, default_bus=settings.default_bus, monitor=monitor, cancel=cancel
        )
        filename = out.name
        if fmt == "csv":
            # one download for the CLI's two files; CSV text zips about 10:1
            filename = out.stem + DOWNLOADS["csv"].suffix
            bundle = workdir / filename
            with zipfile.ZipFile(bundle, "w", zipfile.ZIP_DEFLATED) as zf:
                for part in stats.outputs:
                    zf.write(part, part.name)
            out = bundle
        return Converted(workdir, out, filename, stats)
    except ExportError as exc:
        shutil.rmtree(workdir, ignore_errors=True)
        # the client never sees server paths: the temporary folder is nobody's business
        raise type(exc)(str(exc).replace(f"{workdir}{os.sep}", "")) from None
    except BaseException:
        shutil.rmtree(workdir, ignore_errors=True)
        raise


def _discard(future: asyncio.Future[Converted]) -> None:
    """The client went away while converting: drop the result if the thread finished
    before it saw the cancel (else it left nothing behind)."""
    if not future.cancelled() and future.exception() is None:
        shutil.rmtree(future.result().workdir, ignore_errors=True)


class TempFileResponse(FileResponse):
    """A FileResponse whose folder is removed and whose export slot is freed once the
    response ends: sent, the client gone, or aborted because its reader stopped
    reading (the server's write stall timeout). So at most ``MAX_EXPORTS`` converted
    files exist at once, however many responses are left unread."""

    def __init__(self, converted: Converted, slots: ExportSlots, **kwargs: Any) -> None:
        super().__init__(converted.path, filename=converted.filename, **kwargs)
        self.workdir = converted.workdir
        self.slots = slots

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        try:
            await super().__call__(scope, receive, send)
        finally:
            shutil.rmtree(self.workdir, ignore_errors=True)
            self.slots.release()


async def _disconnected(request: Request) -> None:
    """Returns when the client has gone away (a GET's body is empty: the next message
    is the disconnect)."""
    while (await request.receive())["type"] != "http.disconnect":
        pass


def _header_text(text: str, limit: int = 200) -> str:
    """One line of printable ASCII for a response header."""
    clean = "".join(c if " " <= c <= "~" else " " for c in text)
    return clean[:limit]


def _one_line_error(exc: Exception, src: FsPath) -> str:
    # no server paths for the client: the recording's name says which file
    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return text.replace(str(src), src.name)


EXPORT_HEADERS: Final[dict[str, Any]] = {
    "X-Canwatch-Frames": {"description": "frames read", "schema": {"type": "integer"}},
    "X-Canwatch-Bad-Lines": {
        "description": "lines that were not frames, skipped (damage, a cut last line)",
        "schema": {"type": "integer"},
    },
    "X-Canwatch-Read-Error": {
        "description": "present when reading stopped early; what came before is exported",
        "schema": {"type": "string"},
    },
}


@router.get(
    "/api/recordings/{name}/export",
    response_class=FileResponse,
    responses={
        200: {
            "description": "the converted file, as an attachment",
            "content": {
                "application/octet-stream": {},
                "application/zip": {},
                "text/plain": {},
            },
            "headers": EXPORT_HEADERS,
        },
        404: {"model": protocol.ErrorResponse, "description": "no recording of that name"},
        409: {"model": protocol.ErrorResponse, "description": "still being recorded"},
        422: {
            "model": protocol.ErrorResponse,
            "description": "bad parameters, or nothing in the file could be read as CAN frames",
        },
        500: {"model": protocol.ErrorResponse, "description": "the conversion failed"},
        503: {
            "model": protocol.ErrorResponse,
            "description": "another export is running; try again after Retry-After seconds",
            "headers": {"Retry-After": {"schema": {"type": "integer"}}},
        },
    },
)
async def export_recording(
    request: Request,
    runtime: RuntimeDep,
    settings: SettingsDep,
    name: Annotated[
        str, Path(min_length=1, max_length=255, description="file name in the recordings folder")
    ],
    to: Annotated[ExportFormat, Query(description="what to convert to, as canwatch export --to")],
) -> Response:
    """A finished recording converted like ``canwatch export NAME --to TO``."""
    # looked up in the listing (one directory scan, no frame count), never joined as given
    found = runtime.recordings.locate(name)
    if found is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no recording named {name!r}")
    if found.active:
        raise HTTPException(
            status.HTTP_409_CONFLICT,
            f"{name} is still being recorded: stop the recording, then export it",
        )
    slots = export_slots_of(request.app)
    if not slots.try_acquire():
        raise HTTPException(
            status.HTTP_503_SERVICE_UNAVAILABLE,
            "another export is running (one at a time, to keep the live view responsive)",
            headers={"Retry-After": str(RETRY_AFTER_S)},
        )
    # The slot is held from here until the response ends (TempFileResponse), or until
    # the conversion thread has really stopped when there is no response to send.
    try:
        converted = await _convert_unless_gone(request, found.path, to, settings, slots)
    except (ExportError, ConfigError) as exc:
        if not found.path.exists():
            raise HTTPException(status.HTTP_404_NOT_FOUND, f"{name} was removed") from None
        raise HTTPException(
            status.HTTP_500_INTERNAL_SERVER_ERROR,
            f"cannot export {name} to {to}: {_one_line_error(exc, found.path)}",
        ) from None
    if converted is None:  # the client went away: nobody reads an answer
        return Response(status_code=499)
    handed_over = False
    try:
        stats = converted.stats
        if stats.frames == 0 and (stats.bad_lines or stats.read_error):
            shutil.rmtree(converted.workdir, ignore_errors=True)
            why = f"{stats.bad_lines} bad lines" if stats.bad_lines else stats.read_error
            raise HTTPException(
                status.HTTP_422_UNPROCESSABLE_CONTENT,
                f"{name}: no CAN frame could be read ({why})",
            )
        headers = {
            "X-Canwatch-Frames": str(stats.frames),
            "X-Canwatch-Bad-Lines": str(stats.bad_lines),
        }
        if stats.read_error:
            headers["X-Canwatch-Read-Error"] = _header_text(stats.read_error)
        response = TempFileResponse(
            converted, slots, media_type=DOWNLOADS[to].media_type, headers=headers
        )
        handed_over = True
        return response
    finally:
        if not handed_over:
            slots.release()


async def _convert_unless_gone(
    request: Request, src: FsPath, fmt: ExportFormat, settings: Settings, slots: ExportSlots
) -> Converted | None:
    """Convert in a worker thread. The result, and with it the slot, goes to the
    caller; when the client went away first, or on an error, this frees the slot
    itself once the thread has stopped (at its next batch of frames) and returns None
    or raises."""
    cancel = threading.Event()
    try:
        job = asyncio.get_running_loop().run_in_executor(None, convert, src, fmt, settings, cancel)
    except BaseException:
        slots.release()
        raise
    gone = asyncio.ensure_future(_disconnected(request))
    try:
        waiting: list[asyncio.Future[Any]] = [job, gone]
        await asyncio.wait(waiting, return_when=asyncio.FIRST_COMPLETED)
    except asyncio.CancelledError:
        # the server is stopping (or an in-process client was cancelled): stop the
        # thread at its next batch, drop what it wrote, free the slot when it stopped
        cancel.set()
        job.add_done_callback(_discard)
        job.add_done_callback(lambda _: slots.release())
        raise
    finally:
        gone.cancel()
    if not job.done():
        # the client hung up: stop converting instead of finishing a file nobody reads,
        # and keep the slot until the thread has really stopped (the CPU is busy until)
        cancel.set()
        with contextlib.suppress(Exception):
            await asyncio.shield(job)
        _discard(job)
        slots.release()
        return None
    try:
        return job.result()
    except BaseException:
        slots.release()
        raise
