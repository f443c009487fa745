"""Reading a recording back as the event stream: lazily, in seq order, truncated files too.

The replay screen uses :class:`Recording`; scripts use :func:`read_events`. Both stream the file
(they never load it whole) and work on a file whose writer was killed.
"""

from __future__ import annotations

import base64
import binascii
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator

import numpy as np

from .decode import check_event, check_image, decode_body, finite, image_side
from .errors import RecordingError
from .scan import ScanStats, iter_messages
from .text import printable
from .topics import DEPTH_TOPIC, EVENT_TOPIC_PREFIX, RGB_TOPIC, EventAssembler

IMAGE_TOPICS = (RGB_TOPIC, DEPTH_TOPIC)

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
        where = f"{path}: message on {printable(channel.topic)} (MCAP seq {message.sequence})"
        body = decode_body(message.data, where)
        if channel.topic in IMAGE_TOPICS:
            check_image(body, where)
        elif channel.topic.startswith(EVENT_TOPIC_PREFIX):
            check_event(body, where)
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
    """The :class:`Frame` of a ``camera`` event dict (RecordingError if its fields do not fit)."""
    where = f"camera event seq={event.get('seq')}"
    data = event.get("data")
    if not isinstance(data, dict):
        raise RecordingError(f"{where}: no frame data")
    return Frame(
        seq=event["seq"], step=event.get("step", 0), t_lab=finite(event.get("t_lab"), "t_lab", where),
        t_wall=finite(event.get("t_wall"), "t_wall", where), width=image_side(data.get("width"), "width", where),
        height=image_side(data.get("height"), "height", where),
        intrinsics=tuple(finite(data.get(k, 0.0), k, where) for k in ("fx", "fy", "cx", "cy")),  # type: ignore[arg-type]
        rgb_jpeg=_b64(data.get("rgb_jpeg_b64"), where), depth_u16=_b64(data.get("depth_u16_b64"), where),
    )


def _b64(value: Any, where: str) -> bytes | None:
    if value is None:
        return None
    if not isinstance(value, str):
        raise RecordingError(f"{where}: image data is not base64 text")
    try:
        return base64.b64decode(value, validate=True)
    except (binascii.Error, ValueError) as exc:
        raise RecordingError(f"{where}: image data is not base64 ({exc})") from None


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
