"""``/api/recordings``: record every bus to a candump .log in the record directory.

``POST`` starts (the name comes from the heartbeat or the clock, never the client),
``DELETE`` stops, ``GET`` lists, ``GET /{name}`` downloads a listed file. Starting and
stopping need the control permission (see :mod:`canwatch.api.deps`).
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Path, status
from fastapi.responses import FileResponse

from canwatch.api import schemas
from canwatch.api.deps import ControlDep, RuntimeDep
from canwatch.record import Recorder, RecordingError, RecordingInfo

router = APIRouter(tags=["recordings"])

ERRORS: dict[int | str, dict[str, Any]] = {
    401: {"model": schemas.ErrorResponse},
    403: {"model": schemas.ErrorResponse},
    409: {"model": schemas.ErrorResponse},
    503: {"model": schemas.ErrorResponse},
}


def recording_model(info: RecordingInfo) -> schemas.Recording:
    return schemas.Recording(
        name=info.name, size=info.size, frames=info.frames, active=info.active, error=info.error
    )


def _model_of(runtime_recorder: Recorder, info: RecordingInfo | None) -> schemas.Recording:
    if info is not None:
        return recording_model(info)
    return schemas.Recording(
        name=runtime_recorder.name,
        size=runtime_recorder.bytes_written,
        frames=runtime_recorder.frames,
        active=runtime_recorder.active,
        error=runtime_recorder.error,
    )


@router.get("/api/recordings", response_model=list[schemas.Recording])
def list_recordings(runtime: RuntimeDep) -> list[schemas.Recording]:
    return [recording_model(i) for i in runtime.recordings.list()]


@router.post(
    "/api/recordings",
    response_model=schemas.Recording,
    status_code=status.HTTP_201_CREATED,
    dependencies=[ControlDep],
    responses=ERRORS,
)
def start_recording(runtime: RuntimeDep) -> schemas.Recording:
    try:
        recorder = runtime.start_recording()
    except RecordingError as exc:
        code = (
            status.HTTP_409_CONFLICT
            if runtime.recordings.recording
            else status.HTTP_503_SERVICE_UNAVAILABLE
        )
        raise HTTPException(code, str(exc)) from None
    return _model_of(recorder, runtime.recordings.find(recorder.name))


@router.delete(
    "/api/recordings", response_model=schemas.Recording, dependencies=[ControlDep], responses=ERRORS
)
def stop_recording(runtime: RuntimeDep) -> schemas.Recording:
    recorder = runtime.stop_recording()
    if recorder is None:
        raise HTTPException(status.HTTP_409_CONFLICT, "not recording")
    return _model_of(recorder, runtime.recordings.find(recorder.name))


@router.get(
    "/api/recordings/{name}",
    response_class=FileResponse,
    responses={200: {"content": {"text/plain": {}}}, 404: {"model": schemas.ErrorResponse}},
)
def download_recording(
    runtime: RuntimeDep, name: Annotated[str, Path(min_length=1, max_length=255)]
) -> FileResponse:
    # looked up in the listing, never joined onto the directory as given
    info = runtime.recordings.find(name)
    if info is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no recording named {name!r}")
    return FileResponse(info.path, media_type="text/plain; charset=ascii", filename=info.name)
