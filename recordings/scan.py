"""A tolerant, streaming scan of an MCAP file's top-level records.

Why our own loop rather than ``mcap.stream_reader.StreamReader``: that reader stops at the first
damaged record with an exception, and on a short read it can hand a truncated record's bytes to
the parser. Here a record is parsed only when all of its bytes are in the file, a chunk is used
only when its CRC matches, and a chunk that fails is skipped while the framing after it is still
read. That is what makes "every complete record" recoverable from a file cut at any byte.
"""

from __future__ import annotations

import io
import os
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO, Iterator

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import (
    Attachment, Channel, Chunk, DataEnd, Footer, Header, Message, Metadata, Schema, McapRecord,
)
from mcap.stream_reader import CRCValidationError, breakup_chunk

from .errors import RecordingError

MAGIC = b"\x89MCAP0\r\n"
_RECORD_HEAD = struct.Struct("<BQ")
# Records we parse; indexes and statistics are rebuilt, not trusted.
_PARSED = {
    Opcode.HEADER: Header, Opcode.SCHEMA: Schema, Opcode.CHANNEL: Channel,
    Opcode.ATTACHMENT: Attachment, Opcode.METADATA: Metadata, Opcode.DATA_END: DataEnd,
    Opcode.FOOTER: Footer,
}


@dataclass
class ScanStats:
    """What a scan found besides the records it yielded."""

    bytes_total: int = 0
    bytes_used: int = 0           # up to the end of the last complete record
    chunks_ok: int = 0
    chunks_bad: list[str] = field(default_factory=list)   # why each skipped chunk was rejected
    has_footer: bool = False
    data_section_crc_ok: bool | None = None   # None: not checked (no DataEnd or no CRC)
    stopped_because: str = ""     # empty when the scan reached the footer


def open_recording(path: str | os.PathLike[str]) -> BinaryIO:
    """Open ``path`` for reading with an error message a user can act on."""
    p = Path(path)
    if not p.exists():
        raise RecordingError(f"{p}: no such recording")
    if p.is_dir():
        raise RecordingError(f"{p} is a directory; give the path of a .mcap file")
    f = open(p, "rb")
    magic = f.read(len(MAGIC))
    if magic != MAGIC:
        f.close()
        what = "empty" if not magic else "not an MCAP file (bad magic bytes)"
        raise RecordingError(f"{p} is {what}; expected a recording written by RecordingWriter")
    return f


def scan_records(path: str | os.PathLike[str], stats: ScanStats | None = None,
                 ) -> Iterator[McapRecord]:
    """Yield Header, Schema, Channel, Message, Attachment, Metadata, DataEnd and Footer records.

    Chunks are opened (CRC-checked) and their Schema/Channel/Message records yielded in order.
    Stops quietly at a truncated tail; ``stats`` (if given) says where and why.
    """
    stats = stats if stats is not None else ScanStats()
    f = open_recording(path)
    with f:
        f.seek(0, io.SEEK_END)
        stats.bytes_total = f.tell()
        f.seek(len(MAGIC))
        crc = zlib.crc32(MAGIC)
        pos = len(MAGIC)
        stats.bytes_used = pos
        while True:
            head = f.read(_RECORD_HEAD.size)
            if len(head) < _RECORD_HEAD.size:
                stats.stopped_because = ("end of file before the footer" if not head
                                         else f"record header cut at byte {pos}")
                return
            opcode, length = _RECORD_HEAD.unpack(head)
            if length > stats.bytes_total - pos - _RECORD_HEAD.size:
                stats.stopped_because = (f"record (opcode 0x{opcode:02x}) at byte {pos} needs "
                                         f"{length} bytes, file has "
                                         f"{stats.bytes_total - pos - _RECORD_HEAD.size}")
                return
            body = f.read(length)
            pos += _RECORD_HEAD.size + length
            if opcode == Opcode.CHUNK:
                yield from _open_chunk(body, pos, stats)
            elif opcode in _PARSED:
                try:
                    record = _PARSED[opcode].read(ReadDataStream(io.BytesIO(body)))
                except (McapError, struct.error, UnicodeDecodeError, ValueError) as exc:
                    stats.stopped_because = f"garbled record (opcode 0x{opcode:02x}) at {pos}: {exc}"
                    return
                if isinstance(record, DataEnd):
                    if record.data_section_crc:
                        stats.data_section_crc_ok = record.data_section_crc == crc
                if isinstance(record, Footer):
                    stats.has_footer = True
                    stats.bytes_used = pos
                    yield record
                    return
                yield record
            stats.bytes_used = pos
            # The data-section CRC covers everything before the DataEnd record.
            crc = zlib.crc32(head, crc)
            crc = zlib.crc32(body, crc)


def _open_chunk(body: bytes, end: int, stats: ScanStats) -> Iterator[McapRecord]:
    try:
        chunk = Chunk.read(ReadDataStream(io.BytesIO(body)))
        records = breakup_chunk(chunk, validate_crc=True)
    except CRCValidationError:
        stats.chunks_bad.append(f"chunk ending at byte {end}: CRC mismatch")
        return
    except Exception as exc:  # noqa: BLE001 - zstd/lz4/struct errors all mean "damaged chunk"
        stats.chunks_bad.append(f"chunk ending at byte {end}: {type(exc).__name__}: {exc}")
        return
    stats.chunks_ok += 1
    yield from records


def iter_messages(path: str | os.PathLike[str], stats: ScanStats | None = None,
                  ) -> Iterator[tuple[Channel, Message]]:
    """Messages in file order with their channel; tolerant of a truncated or damaged file."""
    channels: dict[int, Channel] = {}
    for record in scan_records(path, stats):
        if isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Message):
            channel = channels.get(record.channel_id)
            if channel is not None:
                yield channel, record
