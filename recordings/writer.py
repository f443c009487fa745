"""Crash-safe MCAP writer for one trial's event stream.

Durability design (measured in docs/recordings.md):

The Python ``mcap`` writer keeps the open chunk (1 MiB by default) in memory, so ``kill -9``
loses up to a megabyte of events, and the file has no summary, so indexed readers refuse it.
We instead close a chunk after every event (``chunk_size=0``: the chunk is finalised as soon as
it holds a message, and we put all of an event's messages into it), then flush Python's buffer
to the kernel. Each chunk carries a CRC32 of its content; the streaming scanner in
:mod:`recordings.scan` yields every chunk that is complete and whose CRC matches.

"Acknowledged" means :meth:`RecordingWriter.write` returned. At that point:

- ``durability="process"`` (default): the event's chunk has been handed to the OS with
  ``write(2)``; it survives the writer process dying at any moment (``kill -9``, a crash in
  native code), not a kernel panic or power loss.
- ``durability="power"``: additionally ``fsync(2)``-ed; it survives power loss on a disk that
  honours flushes. This costs a disk round trip per event.

A file that was closed normally additionally has the summary section (chunk/attachment/metadata
indexes, statistics), so indexed readers and seeking work; a crashed file is made whole again
with :func:`recordings.recover`.
"""

from __future__ import annotations

import os
import platform
import stat
import time
from importlib import metadata as importlib_metadata
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO, Literal, Mapping

from mcap.writer import CompressionType, Writer

from .errors import RecordingError
from .topics import encode, schema_bytes, split_event, wall_ns

FORMAT_VERSION = "labevolver-recording/1"
METADATA_NAME = "labevolver.recording"
Durability = Literal["process", "power"]
#: What to do when the recording's path exists: refuse, take the next free name
#: (``r.mcap`` -> ``r-2.mcap``), or replace the file (``--force``).
IfExists = Literal["error", "new_name", "replace"]

_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}


def software_versions() -> dict[str, str]:
    """Versions that explain how a recording was made (written into its metadata)."""
    versions = {"python": platform.python_version()}
    for dist in ("labevolver-console", "mcap", "mujoco", "numpy"):
        try:
            versions[dist] = importlib_metadata.version(dist)
        except importlib_metadata.PackageNotFoundError:
            versions[dist] = "not installed"
    return versions


class RecordingWriter:
    """Writes a trial's events to an MCAP file, one durable chunk per event.

    Use as a context manager; :meth:`close` writes the summary. Not thread-safe: give it one
    producer (the trial loop's recorder).

    Args:
        path: output ``.mcap`` file. It is created exclusively (``O_EXCL``), so an existing
            recording is never silently replaced, not even by a second writer starting at the
            same moment; ``if_exists`` says what happens instead. ``self.path`` is the file
            actually written.
        metadata: file metadata (trial_id, lab_profile_id, ...); values are stringified.
        attachments: ``name -> (media_type, bytes)``, e.g. the scene MJCF and run config.
        durability: ``"process"`` or ``"power"``, see the module docstring.
        compression: chunk compression, ``"zstd"`` (default), ``"lz4"`` or ``"none"``.
        if_exists: ``"error"`` (default: RecordingError), ``"new_name"`` (the next free
            ``NAME-2.mcap``, ``NAME-3.mcap``...) or ``"replace"``.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        metadata: Mapping[str, Any] | None = None,
        attachments: Mapping[str, tuple[str, bytes]] | None = None,
        *,
        durability: Durability = "process",
        compression: str = "zstd",
        if_exists: IfExists = "error",
    ) -> None:
        if durability not in ("process", "power"):
            raise RecordingError(f"durability must be 'process' or 'power', not {durability!r}")
        if compression not in _COMPRESSION:
            raise RecordingError(
                f"compression must be one of {sorted(_COMPRESSION)}, not {compression!r}")
        self.path, self._file = create_recording_file(Path(path), if_exists)
        self._fsync = durability == "power"
        self._mcap = Writer(
            self._file,
            chunk_size=0,  # finalise the chunk after every event: nothing waits in memory
            compression=_COMPRESSION[compression],
            enable_crcs=True,
            enable_data_crcs=True,
        )
        self._mcap.start(profile="", library=f"{FORMAT_VERSION} (mcap-python)")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._closed = False
        self.events_written = 0
        self.last_seq: int | None = None
        meta = {"format": FORMAT_VERSION, "durability": durability,
                "created_unix_s": f"{time.time():.3f}"}
        meta.update({f"version.{k}": v for k, v in software_versions().items()})
        for key, value in (metadata or {}).items():
            meta[str(key)] = value if isinstance(value, str) else encode_value(value)
        self._mcap.add_metadata(METADATA_NAME, meta)
        for name, (media_type, data) in (attachments or {}).items():
            self.add_attachment(name, media_type, data)
        self._sync()

    def add_attachment(self, name: str, media_type: str, data: bytes) -> None:
        """Attach a file (e.g. ``scene.xml``, ``run_config.json``); durable on return."""
        self._check_open()
        now = time.time_ns()
        self._mcap.add_attachment(create_time=now, log_time=now, name=name,
                                  media_type=media_type, data=bytes(data))
        self._sync()

    def write(self, event: Mapping[str, Any]) -> None:
        """Record one event; returns once it is durable ("acknowledged", see module docstring).

        Raises:
            RecordingError: the event lacks envelope fields or is not strict JSON.
        """
        self._check_open()
        event = _checked(event)
        log_time = wall_ns(event["t_wall"])
        seq = event["seq"]
        try:
            messages = [(m, encode(m.body)) for m in split_event(event)]
        except (TypeError, ValueError) as exc:
            raise RecordingError(
                f"event seq={seq} type={event['type']!r} is not JSON-serialisable ({exc}); "
                "convert numpy values to float/int and NaN to None before emitting it") from exc
        for message, payload in messages:
            channel_id = self._channel(message.topic, message.schema_name)
            self._mcap.add_message(channel_id=channel_id, log_time=log_time, data=payload,
                                   publish_time=log_time, sequence=seq & 0xFFFFFFFF)
        self._sync()
        self.events_written += 1
        self.last_seq = seq

    def close(self) -> None:
        """Write the summary section and footer, and close the file. Idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            self._mcap.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
        finally:
            self._file.close()

    def __enter__(self) -> "RecordingWriter":
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def _channel(self, topic: str, schema_name: str) -> int:
        channel_id = self._channels.get(topic)
        if channel_id is None:
            schema_id = self._schemas.get(schema_name)
            if schema_id is None:
                schema_id = self._mcap.register_schema(schema_name, "jsonschema",
                                                       schema_bytes(schema_name))
                self._schemas[schema_name] = schema_id
            channel_id = self._mcap.register_channel(topic, "json", schema_id)
            self._channels[topic] = channel_id
        return channel_id

    def _sync(self) -> None:
        self._file.flush()
        if self._fsync:
            os.fsync(self._file.fileno())

    def _check_open(self) -> None:
        if self._closed:
            raise RecordingError(f"recording {self.path} is closed; open a new RecordingWriter")


def create_recording_file(path: Path, if_exists: IfExists = "error") -> tuple[Path, BinaryIO]:
    """Create ``path`` for writing without ever replacing a file unless ``if_exists="replace"``.

    Returns the path actually created and its open file. Raises RecordingError saying what to do
    when the path exists (``"error"``), its folder is missing, or it cannot be written.
    """
    if if_exists not in ("error", "new_name", "replace"):
        raise RecordingError(f"if_exists must be 'error', 'new_name' or 'replace', not {if_exists!r}")
    candidates = [path]
    if if_exists == "new_name":
        candidates += [path.with_name(f"{path.stem}-{n}{path.suffix}") for n in range(2, 10_000)]
    for candidate in candidates:
        if if_exists == "replace" and candidate.is_symlink():
            raise RecordingError(f"{candidate} is a symbolic link; a recording is never written through one: give the real path")
        try:
            if if_exists == "replace":
                return candidate, _replacing(candidate)
            return candidate, open(candidate, "xb")  # O_EXCL: never follows a symlink either
        except FileExistsError:
            if candidate.is_dir():
                raise RecordingError(f"{candidate} is a folder; give a .mcap file name, or the folder to get one file per trial") from None
            if if_exists == "error":
                raise RecordingError(f"{candidate} exists and is not replaced: choose a new name, or replace it on purpose (--force)") from None
        except IsADirectoryError:
            raise RecordingError(f"{candidate} is a folder; give a .mcap file name") from None
        except FileNotFoundError:
            raise RecordingError(f"cannot create recording {candidate}: its folder {candidate.parent} does not exist") from None
        except OSError as exc:
            raise RecordingError(f"cannot create recording {candidate}: {exc.strerror}; record to a folder you can write") from exc
    raise RecordingError(f"{path}: no free name left beside it; choose another name")


def _replacing(path: Path) -> BinaryIO:
    """Open ``path`` to replace a regular file (``--force``): never a link, FIFO or device."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0), 0o666)
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise RecordingError(f"{path} is not a regular file (a pipe, device or socket); give a .mcap file name")
    os.set_blocking(fd, True)
    os.ftruncate(fd, 0)
    return os.fdopen(fd, "wb")


_REQUIRED = {"type": str, "trial_id": str, "seq": int, "step": int,
             "t_lab": (int, float), "t_wall": (int, float), "data": dict}


def _checked(event: Mapping[str, Any]) -> dict[str, Any]:
    for key, kind in _REQUIRED.items():
        if key not in event:
            raise RecordingError(
                f"event is missing {key!r} (got keys {sorted(event)}); see docs/contracts.md")
        if not isinstance(event[key], kind) or isinstance(event[key], bool) and kind is int:
            raise RecordingError(
                f"event field {key!r} must be {kind}, got {type(event[key]).__name__}")
    return dict(event)


def encode_value(value: Any) -> str:
    """Metadata values are strings in MCAP; non-strings are stored as JSON."""
    return encode(value).decode() if not isinstance(value, str) else value
