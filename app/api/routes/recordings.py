"""Recordings: list the MCAP files of the data directory, download one."""

from __future__ import annotations

from collections.abc import Iterator

from fastapi import APIRouter, Path
from fastapi.responses import StreamingResponse

from sloshless.app.api.deps import AuthDep, RuntimeDep
from sloshless.app.api.routes.common import errors
from sloshless.app.errors import UnavailableError
from sloshless.app.recordings import ID_PATTERN, RecordingDirectory
from sloshless.app.schemas import RecordingList

router = APIRouter(prefix="/recordings", tags=["recordings"], dependencies=[AuthDep])

MCAP_MEDIA_TYPE = "application/octet-stream"


def _directory(runtime) -> RecordingDirectory:
    if runtime.recordings is None:
        raise UnavailableError("this service does not record (recording.enabled is false)")
    return runtime.recordings


@router.get("", response_model=RecordingList, responses=errors(401))
def list_recordings(runtime: RuntimeDep) -> RecordingList:
    """Every recording, oldest first (the one being written has ``recording: true``)."""
    s = runtime.settings.recording
    items = runtime.recordings.list() if runtime.recordings is not None else []
    return RecordingList(recordings=items, total_bytes=sum(r.size_bytes for r in items),
                         max_total_bytes=s.max_total_bytes, max_file_bytes=s.max_file_bytes,
                         keep_days=s.keep_days, enabled=runtime.recordings is not None)


@router.get("/{recording_id}", response_class=StreamingResponse,
            responses={200: {"content": {MCAP_MEDIA_TYPE: {"schema": {"type": "string",
                                                                       "format": "binary"}}},
                             "description": "the MCAP file"}, **errors(401, 404, 422, 503)})
def download_recording(runtime: RuntimeDep,
                       recording_id: str = Path(pattern=ID_PATTERN, max_length=100,
                                                description="a recording's id"),
                       ) -> StreamingResponse:
    """The MCAP file (open it in Foxglove, or with the ``mcap`` Python reader).

    The file's bytes as they are when the request arrives: the one being written keeps growing,
    so exactly its size then is sent (a plain file response would send what was appended while
    it streams, past its own Content-Length, and break the connection)."""
    path = _directory(runtime).path_of(recording_id)
    size = path.stat().st_size

    def chunks() -> Iterator[bytes]:
        with path.open("rb") as f:
            left = size
            while left > 0:
                chunk = f.read(min(1 << 16, left))
                if not chunk:
                    return
                left -= len(chunk)
                yield chunk

    return StreamingResponse(chunks(), media_type=MCAP_MEDIA_TYPE, headers={
        "Content-Length": str(size), "Content-Disposition": f'attachment; filename="{path.name}"'})
