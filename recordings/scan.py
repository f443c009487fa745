"""A tolerant, streaming scan of an MCAP file's top-level records.

Why our own loop rather than ``mcap.stream_reader.StreamReader``: that reader stops at the first
damaged record with an exception, and on a short read it can hand a truncated record's bytes to
the parser. Here a record is parsed only when all of its bytes are in the file, a chunk is used
only when its CRC matches, and a chunk that fails is skipped while the framing after it is still
read. That is what makes "every complete record" recoverable from a file cut at any byte.

Damage in the middle (a flipped bit in a record's length, a garbled record, a chunk whose CRC
fails) does not end the scan: it resynchronises on the next record that proves itself valid (a
chunk or attachment whose CRC matches, a metadata record that parses exactly) and notes the bytes
it skipped in ``ScanStats.resyncs``. Only when no valid record follows does it stop there.
"""

from __future__ import annotations

import io
import os
import stat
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

from .decode import MAX_CHUNK_BYTES
from .errors import RecordingError

MAGIC = b"\x89MCAP0\r\n"
_RECORD_HEAD = struct.Struct("<BQ")
_OPCODES = frozenset(int(o) for o in Opcode)
#: Records a resynchronising scan accepts as a new footing: each can prove itself valid.
_RESYNC_OPCODES = (Opcode.CHUNK, Opcode.ATTACHMENT, Opcode.METADATA)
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
    resyncs: list[str] = field(default_factory=list)   # damaged stretches skipped, and why
    bytes_skipped: int = 0        # bytes inside the file skipped by resynchronising

    @property
    def damaged_inside(self) -> bool:
        """Something before the end was unreadable (not just a tail cut short by a crash)."""
        return bool(self.chunks_bad or self.resyncs)


def open_recording(path: str | os.PathLike[str]) -> BinaryIO:
    """Open ``path`` for reading with an error message a user can act on.

    Only a regular file is read: a FIFO, device or socket named ``x.mcap`` would block a reader
    for ever or never end, so it is refused before anything is read (opened non-blocking, then
    checked on the descriptor itself, so the path cannot be swapped in between).
    """
    p = Path(path)
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise RecordingError(f"{p}: no such recording") from None
    except IsADirectoryError:
        raise RecordingError(f"{p} is a directory; give the path of a .mcap file") from None
    except OSError as exc:
        raise RecordingError(f"cannot read {p}: {exc.strerror}") from None
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        what = "a directory" if stat.S_ISDIR(mode) else "not a regular file (a pipe, device or socket)"
        raise RecordingError(f"{p} is {what}; give the path of a .mcap file")
    os.set_blocking(fd, True)
    f = os.fdopen(fd, "rb")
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
    Damage inside the file is skipped by resynchronising on the next valid record; the scan
    stops quietly at a truncated tail. ``stats`` (if given) says what was skipped, where and why.
    """
    stats = stats if stats is not None else ScanStats()
    f = open_recording(path)
    with f:
        f.seek(0, io.SEEK_END)
        stats.bytes_total = f.tell()
        crc = zlib.crc32(MAGIC)
        pos = stats.bytes_used = len(MAGIC)
        while True:
            f.seek(pos)
            head = f.read(_RECORD_HEAD.size)
            if len(head) < _RECORD_HEAD.size:
                stats.stopped_because = ("end of file before the footer" if not head
                                         else f"record header cut at byte {pos}")
                return
            opcode, length = _RECORD_HEAD.unpack(head)
            length, body, records, problem = _read_record(f, pos, opcode, length, stats)
            if problem:
                found = _resync(f, pos + 1, stats.bytes_total)
                if found is None:
                    stats.stopped_because = problem + "; no valid record after it"
                    return
                stats.resyncs.append(f"{problem}: skipped bytes {pos}..{found} "
                                     f"({found - pos} bytes), resynchronised at byte {found}")
                stats.bytes_skipped += found - pos
                pos = found
                crc = None  # the data-section CRC cannot match any more
                continue
            pos += _RECORD_HEAD.size + length
            for record in records:
                if isinstance(record, DataEnd) and record.data_section_crc and crc is not None:
                    stats.data_section_crc_ok = record.data_section_crc == crc
                if isinstance(record, DataEnd) and crc is None:
                    stats.data_section_crc_ok = False
                if isinstance(record, Footer):
                    stats.has_footer = True
                    stats.bytes_used = pos
                    yield record
                    return
                yield record
            stats.bytes_used = pos
            if crc is not None:
                # The data-section CRC covers everything before the DataEnd record.
                crc = zlib.crc32(body, zlib.crc32(head, crc))


def _read_record(f: BinaryIO, pos: int, opcode: int, length: int, stats: ScanStats,
                 ) -> tuple[int, bytes, list[McapRecord], str]:
    """Read the record whose header is at ``pos``: (its length, body, parsed records, problem)."""
    remaining = stats.bytes_total - pos - _RECORD_HEAD.size
    if opcode == Opcode.CHUNK:
        own = _chunk_own_length(f.read(min(remaining, 64)))
        f.seek(pos + _RECORD_HEAD.size)
        if own is not None and own != length and own <= remaining:
            # A damaged length field: the chunk's own fields say where it ends (its CRC,
            # checked below, vouches for the content).
            stats.resyncs.append(f"chunk at byte {pos}: record length {length} is damaged; "
                                 f"used the chunk's own length {own}")
            length = own
    if opcode not in _OPCODES:
        return length, b"", [], f"unknown record type 0x{opcode:02x} at byte {pos}"
    if length > remaining:
        return length, b"", [], (f"record (opcode 0x{opcode:02x}) at byte {pos} needs {length} bytes, "
                                 f"file has {remaining}")
    body = f.read(length)
    records: list[McapRecord] = []
    problem = ""
    if opcode == Opcode.CHUNK:
        records, why = _chunk_records(body)
        if why:
            stats.chunks_bad.append(f"chunk at byte {pos}: {why}")
            problem = f"damaged chunk at byte {pos} ({why})"
        else:
            stats.chunks_ok += 1
    elif opcode in _PARSED:
        try:
            records = [_PARSED[opcode].read(ReadDataStream(io.BytesIO(body)))]
        except (McapError, struct.error, UnicodeDecodeError, ValueError, OverflowError, MemoryError) as exc:
            problem = f"garbled record (opcode 0x{opcode:02x}) at byte {pos}: {exc}"
        if opcode == Opcode.ATTACHMENT and not problem and not _attachment_crc_ok(body):
            problem = f"attachment at byte {pos}: CRC mismatch"
    return length, body, records, problem


def _chunk_own_length(prefix: bytes) -> int | None:
    """A chunk record's length as its own fields give it (start, end, sizes, compression, data)."""
    if len(prefix) < 32:
        return None
    comp_len = struct.unpack_from("<I", prefix, 28)[0]
    if comp_len not in (0, 3, 4) or len(prefix) < 40 + comp_len:
        return None
    if bytes(prefix[32:32 + comp_len]) not in (b"", b"lz4", b"zstd"):
        return None
    return 40 + comp_len + struct.unpack_from("<Q", prefix, 32 + comp_len)[0]


def _chunk_records(body: bytes) -> tuple[list[McapRecord], str]:
    """The records of a chunk, or why it cannot be used (CRC mismatch, undecodable)."""
    try:
        chunk = Chunk.read(ReadDataStream(io.BytesIO(body)))
        if chunk.uncompressed_size > MAX_CHUNK_BYTES:
            # Checked before decompressing: a chunk may claim any size (a decompression bomb).
            return [], f"claims {chunk.uncompressed_size} bytes uncompressed, more than a reader accepts ({MAX_CHUNK_BYTES})"
        return list(breakup_chunk(chunk, validate_crc=True)), ""
    except CRCValidationError:
        return [], "CRC mismatch"
    except Exception as exc:  # noqa: BLE001 - zstd/lz4/struct errors all mean "damaged chunk"
        return [], f"{type(exc).__name__}: {exc}"


def _attachment_crc_ok(body: bytes) -> bool:
    """An attachment's CRC32 covers every field before it; 0 means "not computed"."""
    if len(body) < 4:
        return False
    stored = struct.unpack_from("<I", body, len(body) - 4)[0]
    return stored != 0 and zlib.crc32(body[:-4]) == stored


def _resync(f: BinaryIO, start: int, total: int) -> int | None:
    """The position of the next record at or after ``start`` that proves itself valid, or None."""
    f.seek(start)
    data = f.read()
    wanted = bytes(int(o) for o in _RESYNC_OPCODES)
    i = 0
    while True:
        hits = [j for j in (data.find(bytes([b]), i) for b in wanted) if j >= 0]
        if not hits:
            return None
        i = min(hits)
        if _valid_record_at(data, i):
            return start + i
        i += 1


def _valid_record_at(data: bytes, i: int) -> bool:
    if i + _RECORD_HEAD.size > len(data):
        return False
    opcode, length = _RECORD_HEAD.unpack_from(data, i)
    begin = i + _RECORD_HEAD.size
    if length > len(data) - begin:
        return False
    body = data[begin:begin + length]
    if opcode == Opcode.CHUNK:
        # A cheap look at the chunk's framing before decompressing it.
        if length < 40:
            return False
        comp_len = struct.unpack_from("<I", body, 28)[0]
        if comp_len not in (0, 3, 4) or bytes(body[32:32 + comp_len]) not in (b"", b"lz4", b"zstd"):
            return False
        if struct.unpack_from("<Q", body, 32 + comp_len)[0] != length - 40 - comp_len:
            return False
        records, why = _chunk_records(body)
        return not why
    try:
        _PARSED[opcode].read(ReadDataStream(io.BytesIO(body)))
    except Exception:  # noqa: BLE001 - not a record here
        return False
    if opcode == Opcode.ATTACHMENT:
        return _attachment_crc_ok(body)
    # Metadata has no CRC: accept it only when a plausible record header follows it.
    nxt = begin + length
    if nxt + _RECORD_HEAD.size > len(data):
        return False
    op2, len2 = _RECORD_HEAD.unpack_from(data, nxt)
    return op2 in _OPCODES and len2 <= len(data) - nxt - _RECORD_HEAD.size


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
