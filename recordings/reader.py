"""Reading a recording back as the event stream: lazily, in seq order, truncated files too.

The replay screen uses :class:`Recording`; scripts use :func:`read_events`. Both stream the file
(they never load it whole) and work on a file whose writer was killed.
"""

from __future__ import annotations

import base64
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator

import numpy as np

from .errors import RecordingError
from .scan import ScanStats, iter_messages
from .topics import EventAssembler

Event = dict[str, Any]


def read_events(path: str | os.PathLike[str], types: Iterable[str] | None = None,
                ) -> Iterator[Event]:
    """Yield the recorded events as the dicts that were written, in seq order.

    Works on a truncated or damaged file (yields every event whose record is complete and
    passes its CRC). ``types`` filters by event type.
    """
    wanted = set(types) if types is not None else None
    assembler = EventAssembler()
    for channel, message in iter_messages(path):
        try:
            body = json.loads(message.data)
        except ValueError as exc:
            raise RecordingError(
                f"{path}: message on {channel.topic} (seq {message.sequence}) is not JSON: {exc}"
            ) from exc
        event = assembler.feed(channel.topic, message.sequence, body)
        if event is not None and (wanted is None or event.get("type") in wanted):
            yield event


def events_for_steps(path: str | os.PathLike[str], first_step: int, last_step: int,
                     types: Iterable[str] | None = None) -> Iterator[Event]:
    """Events whose ``step`` is in ``[first_step, last_step]`` (inclusive).

    This is how an experience-bank row (trial id + step range) points into a recording.
    """
    if first_step > last_step:
        raise RecordingError(f"first_step {first_step} is after last_step {last_step}")
    for event in read_events(path, types):
        step = event.get("step", 0)
        if step > last_step:
            # Steps never decrease within a trial, so nothing later can match.
            return
        if step >= first_step:
            yield event


@dataclass(frozen=True)
class Frame:
    """One camera frame of a recording, decoded on demand."""

    seq: int
    step: int
    t_lab: float
    t_wall: float
    width: int
    height: int
    intrinsics: tuple[float, float, float, float]   # fx, fy, cx, cy (pixels)
    rgb_jpeg: bytes | None
    depth_u16: bytes | None

    def rgb(self) -> np.ndarray:
        """RGB image as ``(height, width, 3)`` uint8 (decoded from the JPEG)."""
        import cv2  # lazy: only replay and export need pixels

        if self.rgb_jpeg is None:
            raise RecordingError(f"camera frame seq={self.seq} has no RGB image")
        bgr = cv2.imdecode(np.frombuffer(self.rgb_jpeg, np.uint8), cv2.IMREAD_COLOR)
        if bgr is None:
            raise RecordingError(f"camera frame seq={self.seq}: RGB bytes are not a JPEG")
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)

    def depth_mm(self) -> np.ndarray:
        """Depth as ``(height, width)`` uint16 millimetres."""
        if self.depth_u16 is None:
            raise RecordingError(f"camera frame seq={self.seq} has no depth image")
        depth = np.frombuffer(self.depth_u16, dtype="<u2")
        if depth.size != self.width * self.height:
            raise RecordingError(f"camera frame seq={self.seq}: depth has {depth.size} pixels, "
                                 f"expected {self.width}x{self.height}")
        return depth.reshape(self.height, self.width)


def frame_of(event: Event) -> Frame:
    """The :class:`Frame` of a ``camera`` event dict."""
    data = event["data"]
    rgb = data.get("rgb_jpeg_b64")
    depth = data.get("depth_u16_b64")
    return Frame(
        seq=event["seq"], step=event.get("step", 0), t_lab=float(event["t_lab"]),
        t_wall=float(event["t_wall"]), width=int(data["width"]), height=int(data["height"]),
        intrinsics=(float(data.get("fx", 0.0)), float(data.get("fy", 0.0)),
                    float(data.get("cx", 0.0)), float(data.get("cy", 0.0))),
        rgb_jpeg=base64.b64decode(rgb) if rgb is not None else None,
        depth_u16=base64.b64decode(depth) if depth is not None else None,
    )


class Recording:
    """A recorded trial, for replay: lazy iteration, seeking by lab time, camera frames.

    Every method streams the file again from the start; a trial-sized recording (a few
    thousand events, tens of MB) scans in well under a second.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        # Fail now, with a clear message, rather than on first iteration.
        next(iter_messages(self.path, ScanStats()), None)

    def events(self, types: Iterable[str] | None = None) -> Iterator[Event]:
        """All events in seq order (optionally only some types)."""
        return read_events(self.path, types)

    def seek(self, t_lab: float, types: Iterable[str] | None = None) -> Iterator[Event]:
        """Events from the first one at or after lab time ``t_lab`` (s) onwards."""
        started = False
        for event in read_events(self.path, types):
            started = started or float(event["t_lab"]) >= t_lab
            if started:
                yield event

    def steps(self, first_step: int, last_step: int) -> Iterator[Event]:
        """Events of Operator steps ``first_step..last_step`` (see :func:`events_for_steps`)."""
        return events_for_steps(self.path, first_step, last_step)

    def frames(self, t_lab: float | None = None) -> Iterator[Frame]:
        """Camera frames in order, optionally from lab time ``t_lab`` onwards."""
        source = (self.events(["camera"]) if t_lab is None
                  else self.seek(t_lab, ["camera"]))
        for event in source:
            yield frame_of(event)
