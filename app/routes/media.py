"""The study's instruction video and its captions, served by the app itself.

The files are the ones the study file names (checked when it was loaded). Starlette's
FileResponse answers ``Range`` requests (206 with ``Content-Range``), which browsers use to
seek in a video; its refusals of a bad range are plain text, so they are given the JSON
``detail`` every other error of the app has.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from fastapi import APIRouter
from fastapi.responses import FileResponse
from starlette.types import Message, Receive, Scope, Send

from app.design import InstructionVideo
from app.routes.api import DesignDep
from app.services.errors import NotFound

# The files may be replaced between two runs of the server, not during one: a browser keeps
# them for an hour and then revalidates them with their ETag.
MEDIA_CACHE_CONTROL = "public, max-age=3600"
RANGE_REFUSALS = {400: "bad Range header", 416: "Range not satisfiable"}

router = APIRouter(prefix="/media", include_in_schema=False)


class MediaFileResponse(FileResponse):
    """A FileResponse whose 400 and 416 for a bad ``Range`` carry a JSON ``detail``."""

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        refusal: Message | None = None

        async def send_json_refusals(message: Message) -> None:
            nonlocal refusal
            if message["type"] == "http.response.start" and message["status"] in RANGE_REFUSALS:
                refusal = message
                return
            if refusal is None:
                await send(message)
                return
            await _send_refusal(send, refusal, message.get("body", b""), self.path)

        await super().__call__(scope, receive, send_json_refusals)


async def _send_refusal(
    send: Send, start: Message, reason: bytes, path: str | os.PathLike[str]
) -> None:
    status = start["status"]
    detail = f"{RANGE_REFUSALS[status]} for {Path(path).name}"
    if reason:
        detail += f": {reason.decode('utf-8', 'replace').rstrip('.')}"
    if status == 416:
        detail += f"; the file has {Path(path).stat().st_size} bytes"
    body = json.dumps({"detail": detail}).encode()
    kept = [
        (name, value)
        for name, value in start.get("headers", [])
        if name.lower() not in {b"content-length", b"content-type"}
    ]
    headers = [
        *kept,
        (b"content-type", b"application/json"),
        (b"content-length", str(len(body)).encode()),
    ]
    await send({"type": "http.response.start", "status": status, "headers": headers})
    await send({"type": "http.response.body", "body": body})


def _video_of(design: DesignDep) -> InstructionVideo:
    if design.instruction_video is None:
        raise NotFound("this study has no instruction video")
    return design.instruction_video


@router.get("/instruction-video", name="instruction_video")
def instruction_video(design: DesignDep) -> FileResponse:
    """The video file, whole or the requested byte range."""
    video = _video_of(design)
    return MediaFileResponse(
        video.file, media_type=video.media_type, headers={"Cache-Control": MEDIA_CACHE_CONTROL}
    )


@router.get("/instruction-captions.vtt", name="instruction_captions")
def instruction_captions(design: DesignDep) -> FileResponse:
    """The video's WebVTT captions."""
    video = _video_of(design)
    return MediaFileResponse(
        video.captions,
        media_type="text/vtt",
        headers={"Cache-Control": MEDIA_CACHE_CONTROL},
    )
