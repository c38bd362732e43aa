"""The ``replay`` camera: the frames of a recording (formats: :mod:`hilrt.runtime.recording`), in order.

>>> cam = ReplayCamera(ReplayOptions(path="throw"))  # doctest: +SKIP
>>> frame = await cam.read()  # doctest: +SKIP
"""

from __future__ import annotations

import asyncio
import time
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from hilrt.runtime.closing import Closes
from hilrt.runtime.recording import (  # noqa: F401  (the recording API, re-exported for the plugin's users)
    FrameRecorder,
    intrinsics_array,
    intrinsics_from_array,
    load_frame_dir,
    load_frames,
    load_recording,
    save_frame_dir,
    save_frames,
)
from hilrt.runtime.sensors import Frame


class EndOfRecording(EOFError):
    """The replay camera has no more frames (``loop`` off)."""


class ReplayOptions(BaseModel):
    """Options of the ``replay`` camera (``sensors.camera`` section, beside ``name``)."""

    model_config = ConfigDict(extra="forbid")

    path: Path = Field(..., description="recording: .npz or a directory of frames (see hilrt_vision.replay)")
    loop: bool = Field(False, description="start again after the last frame (else EndOfRecording)")
    pace: bool = Field(False, description="wait between frames as long as they were apart when recorded")


class ReplayCamera(Closes):
    """The :class:`~hilrt.runtime.sensors.Camera` ``replay``: the frames of a recording, in order."""

    def __init__(self, options: ReplayOptions) -> None:
        self.options = options
        self.stems, self.frames = load_recording(options.path)
        if not self.frames:
            raise ValueError(f"{options.path} holds no frames")
        self.intrinsics = self.frames[0].intrinsics
        self._i = 0
        self._last: tuple[float, float] | None = None  # (recorded t, wall time) of the previous frame

    def __len__(self) -> int:
        return len(self.frames)

    async def read(self) -> Frame:
        if self._i >= len(self.frames):
            if not self.options.loop:
                raise EndOfRecording(f"end of recording {self.options.path} ({len(self.frames)} frames)")
            self._i, self._last = 0, None
        frame = self.frames[self._i]
        self._i += 1
        if self.options.pace and self._last is not None:
            wait = (frame.t - self._last[0]) - (time.monotonic() - self._last[1])
            if wait > 0:
                await asyncio.sleep(wait)
        self._last = (frame.t, time.monotonic())
        return frame

    def close(self) -> None:
        self.frames = []


def make_replay_camera(options: ReplayOptions, **_: Any) -> ReplayCamera:
    """The plugin factory (``sensors: {camera: {name: replay, path: …}}``)."""
    return ReplayCamera(options)
