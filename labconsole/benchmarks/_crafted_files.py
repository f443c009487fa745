"""Crafted recordings and banks, as an attacker would hand them over (``bench fuzz`` and the tests).

Every recording here has valid checksums where the attack needs them (it is written with the
``mcap`` writer, CRCs on), so it reaches the readers' decoding rather than their framing checks;
the random mutations then damage the framing too. Every bank starts as a real bank and is changed
with a plain DuckDB connection. Deterministic for a seed.
"""

from __future__ import annotations

import json
import random
import sqlite3
from pathlib import Path
from typing import Any, Callable

from mcap.writer import CompressionType, Writer

SECRET = "labconsole-outside-file-7c1e"

_BASE = {"type": "sensor", "trial_id": "ph-s1-fuzz", "seq": 0, "step": 0, "t_lab": 0.0, "t_wall": 1_765_612_345.0,
         "data": {"balance_g": 1.0, "balance_stable": True, "ph": 7.0, "ec_us_cm": 10.0}}


def _event(seq: int, kind: str = "sensor", **data: Any) -> dict[str, Any]:
    return {**_BASE, "type": kind, "seq": seq, "step": seq // 4, "t_lab": seq * 0.1, "data": data or dict(_BASE["data"])}


def write_mcap(path: Path, messages: list[tuple[str, bytes, int]], *, metadata: dict[str, str] | None = None,
               attachments: dict[str, bytes] | None = None, schema: bytes = b"{}", compression: str = "zstd") -> Path:
    """An MCAP file with the given (topic, body bytes, sequence) messages, CRCs on."""
    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.LZ4 if compression == "lz4" else CompressionType.ZSTD, enable_crcs=True)
        w.start(profile="", library="labevolver-recording/1 (crafted)")
        w.add_metadata("labevolver.recording", metadata or {"trial_id": "ph-s1-fuzz"})
        for name, data in (attachments or {}).items():
            w.add_attachment(create_time=0, log_time=0, name=name, media_type="application/octet-stream", data=data)
        sid = w.register_schema("labevolver.event.sensor", "jsonschema", schema)
        channels: dict[str, int] = {}
        for topic, body, seq in messages:
            if topic not in channels:
                channels[topic] = w.register_channel(topic, "json", sid)
            w.add_message(channels[topic], log_time=seq, data=body, publish_time=seq, sequence=seq & 0xFFFFFFFF)
        w.finish()
    return path


def _stream(bad: bytes | None = None, topic: str = "/events/sensor", at: int = 3, n: int = 8) -> list[tuple[str, bytes, int]]:
    out = [("/events/sensor", json.dumps(_event(i)).encode(), i) for i in range(n)]
    if bad is not None:
        out[at] = (topic, bad, at)
    return out


def _deep(levels: int) -> bytes:
    return ("[" * levels + "]" * levels).encode()


def _envelope(**changes: Any) -> bytes:
    return json.dumps({**_event(3), **changes}).encode()


#: Message bodies that are JSON-framed attacks on the envelope and its payload.
BODIES: dict[str, bytes] = {
    "null": b"null", "list": b"[1,2]", "string": b'"x"', "number": b"7", "empty": b"", "not json": b"{oops",
    "invalid utf-8": b'{"type": "\xff\xfe"}', "NaN lab time": _envelope(t_lab=0.0).replace(b'"t_lab": 0.0', b'"t_lab": NaN'),
    "Infinity wall time": _envelope().replace(b'"t_wall": 1765612345.0', b'"t_wall": 1e999'),
    "string seq": _envelope(seq="3"), "negative seq": _envelope(seq=-3), "huge seq": _envelope(seq=2**70),
    "float seq": _envelope(seq=3.5), "bool seq": _envelope(seq=True), "null seq": _envelope(seq=None),
    "string step": _envelope(step="a"), "negative step": _envelope(step=-1), "string t_lab": _envelope(t_lab="soon"),
    "data is a list": _envelope(data=[1]), "data is null": _envelope(data=None), "no type": _envelope(type=None),
    "type is a number": _envelope(type=5), "type is empty": _envelope(type=""),
    "deep nesting 100k": _deep(100_000), "deep nesting 500": b'{"type":"sensor","data":' + _deep(500) + b"}",
    "deep data 80": _envelope(data={"x": json.loads(_deep(80))}),
    "sensor ph is text": _envelope(data={"ph": "acid", "balance_g": 1.0, "balance_stable": True, "ec_us_cm": 1.0}),
    "camera width text": _envelope(type="camera", data={"frame_id": "c", "width": "wide", "height": 4}),
    "camera width huge": _envelope(type="camera", data={"frame_id": "c", "width": 10**9, "height": 10**9}),
    "camera bad base64": _envelope(type="camera", data={"frame_id": "c", "width": 4, "height": 4, "rgb_jpeg_b64": "!!!", "depth_u16_b64": "??"}),
    "camera depth wrong size": _envelope(type="camera", data={"frame_id": "c", "width": 4, "height": 4, "depth_u16_b64": "AAAA"}),
    "camera payload topics odd": _envelope(type="camera", _payload_topics={"data": "/events/sensor", "x": 5},
                                           data={"frame_id": "c", "width": 4, "height": 4}),
    "payload topics a list": _envelope(_payload_topics=[1, 2]),
    "state A is a list": _envelope(type="state", data={"A": [1, 2], "E": "x"}),
    "state poses wrong": _envelope(type="state", data={"A": {"tool_pose": ["a"] * 7}, "E": {"b": {"pose": [1e308] * 7}}}),
    "gate allowed text": _envelope(type="gate", data={"allowed": "maybe", "layer": 5}),
    "retrieval experience text": _envelope(type="retrieval", data={"experience": "many"}),
    "log with escapes": _envelope(type="log", data={"level": "\x1b[31m", "message": "\x1b]0;owned\x07", "name": "\x1b[2J"}),
    "trial.end metrics odd": _envelope(type="trial.end", data={"success": "yes", "metrics": [1]}),
    "unknown type": _envelope(type="x" * 300, data={"a": {"b": [None] * 1000}}),
    "long string": _envelope(data={"ph": 7.0, "note": "y" * 2_000_000}),
    "image on rgb topic not dict": b"[]",
}


def _mcap_attacks() -> dict[str, Callable[[Path], Path]]:
    """Attacks on the MCAP level (checksums still valid)."""
    esc = "\x1b]0;pwned\x07\x1b[2J\x9b31m"
    return {
        "seq 0 and 2^32-1": lambda p: write_mcap(p, [("/events/sensor", json.dumps(_event(0)).encode(), 0),
                                                     ("/events/sensor", json.dumps(_event(2**32 - 1)).encode(), 2**32 - 1)]),
        "seq 0 and 2^53-1": lambda p: write_mcap(p, [("/events/sensor", json.dumps(_event(0)).encode(), 0),
                                                     ("/events/sensor", json.dumps(_event(2**53 - 1)).encode(), 2**53 - 1)]),
        "metadata with escapes": lambda p: write_mcap(p, _stream(), metadata={"trial_id": esc, esc: esc, "lab_profile_id": esc}),
        "topic with escapes": lambda p: write_mcap(p, _stream(_envelope(), topic=f"/events/{esc}")),
        "attachment name with escapes": lambda p: write_mcap(p, _stream(), attachments={esc: b"x"}),
        "schema not json": lambda p: write_mcap(p, _stream(), schema=b"{nope"),
        "schema a list": lambda p: write_mcap(p, _stream(), schema=b"[1]"),
        "schema deep": lambda p: write_mcap(p, _stream(), schema=_deep(50_000)),
        "schema with odd keywords": lambda p: write_mcap(p, _stream(), schema=b'{"type": 5, "required": 3, "properties": [], "enum": 7}'),
        "lz4 chunks": lambda p: write_mcap(p, _stream(), compression="lz4"),
        "image messages only": lambda p: write_mcap(p, [("/camera/rgb", json.dumps({"data": "x" * 100}).encode(), i) for i in range(50)]),
        "image data not text": lambda p: write_mcap(p, [("/camera/rgb", b'{"data": 5}', 3)] + _stream()),
        "no events": lambda p: write_mcap(p, []),
        "chunk claims exabytes": _chunk_bomb,
    }


def _chunk_bomb(path: Path) -> Path:
    """A chunk whose header claims 2**62 bytes uncompressed (a reader must not allocate them)."""
    import struct

    write_mcap(path, _stream(), compression="lz4")
    data = bytearray(path.read_bytes())
    i = data.find(b"\x06", 8)  # first chunk record (opcode 0x06)
    while i >= 0:
        length = struct.unpack_from("<Q", data, i + 1)[0]
        if 40 < length < len(data):
            struct.pack_into("<Q", data, i + 9 + 16, 2**62)  # uncompressed_size after start/end times
            break
        i = data.find(b"\x06", i + 1)
    path.write_bytes(bytes(data))
    return path


def crafted_recordings(folder: Path, count: int = 200, seed: int = 0) -> list[tuple[str, Path]]:
    """``count`` crafted recordings: every named attack once, then random mutations of them."""
    folder.mkdir(parents=True, exist_ok=True)
    out: list[tuple[str, Path]] = []
    for i, (name, body) in enumerate(BODIES.items()):
        topic = "/camera/rgb" if name.startswith("image") else "/events/sensor"
        out.append((f"body: {name}", write_mcap(folder / f"body-{i:03d}.mcap", _stream(body, topic=topic))))
    for i, (name, make) in enumerate(_mcap_attacks().items()):
        out.append((f"mcap: {name}", make(folder / f"mcap-{i:03d}.mcap")))
    rng = random.Random(seed)
    sources = [p for _, p in out]
    n = 0
    while len(out) < count:
        data = bytearray(rng.choice(sources).read_bytes())
        how = rng.choice(("flip", "truncate", "splice", "zero"))
        if how == "flip":
            for _ in range(rng.randint(1, 8)):
                data[rng.randrange(8, len(data))] ^= 1 << rng.randrange(8)
        elif how == "truncate":
            data = data[: rng.randrange(8, len(data))]
        elif how == "splice":
            at = rng.randrange(8, len(data))
            data[at:at] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 64)))
        else:
            at = rng.randrange(8, len(data))
            data[at:at + 16] = b"\xff" * 16
        p = folder / f"mutant-{n:03d}.mcap"
        p.write_bytes(bytes(data))
        out.append((f"mutant {n}: {how}", p))
        n += 1
    return out


#: DuckDB statements that turn a real bank into an attack (SECRET_FILE: a file outside the bank).
BANK_ATTACKS: dict[str, tuple[str, ...]] = {
    "experiences a view over read_text": ("DROP TABLE experiences", "CREATE VIEW experiences AS SELECT content AS text FROM read_text('SECRET_FILE')"),
    "experiences a view over read_csv": ("DROP TABLE experiences", "CREATE VIEW experiences AS SELECT * FROM read_csv('SECRET_FILE', header=false)"),
    "trials a view over glob": ("DROP TABLE trials", "CREATE VIEW trials AS SELECT file AS trial_id FROM glob('/etc/*')"),
    "macro max reads a file": ("CREATE MACRO max(x) AS (SELECT content FROM read_text('SECRET_FILE'))",),
    "macro avg forges": ("CREATE MACRO avg(x) AS 42",),
    "macro count forges": ("CREATE MACRO count(x) AS 1",),
    "macro coalesce": ("CREATE MACRO coalesce(a, b) AS 0",),
    "table macro": ("CREATE MACRO t_all() AS TABLE SELECT 1 AS x",),
    "view of the bank reads a file": ("CREATE OR REPLACE VIEW memory_growth AS SELECT content AS tick FROM read_text('SECRET_FILE')",),
    "extra view": ("CREATE VIEW leak AS SELECT content FROM read_text('SECRET_FILE')",),
    "extra table": ("CREATE TABLE extra (x INT)",),
    "score as text": ("ALTER TABLE experiences ALTER COLUMN score TYPE VARCHAR",),
    "kind nullable": ("ALTER TABLE experiences ALTER COLUMN kind DROP NOT NULL",),
    "default reads a setting": ("ALTER TABLE retrievals ALTER COLUMN goal_text SET DEFAULT (current_setting('threads'))",),
    "enum type": ("CREATE TYPE mood AS ENUM ('a')",),
    "sequence": ("CREATE SEQUENCE s1",),
    "other schema": ("CREATE SCHEMA other", "CREATE TABLE other.experiences (x INT)"),
    "text trial_clock": ("UPDATE bank_meta SET value = 'soon' WHERE key = 'trial_clock'",),
    "negative trial_clock": ("UPDATE bank_meta SET value = '-4' WHERE key = 'trial_clock'",),
    "huge trial_clock": ("UPDATE bank_meta SET value = '99999999999999999999999' WHERE key = 'trial_clock'",),
    "schema_version newer": ("UPDATE bank_meta SET value = '999' WHERE key = 'schema_version'",),
    "unknown kind": ("UPDATE experiences SET kind = 'rumour'",),
    "condition a list": ("UPDATE experiences SET condition = '[1, 2]'",),
    "payload a string": ("UPDATE experiences SET payload = '\"x\"'",),
    "NaN score": ("UPDATE experiences SET score = 'nan'::DOUBLE",),
    "inf embedding": ("UPDATE experiences SET embedding = list_transform(embedding, lambda x: 'inf'::FLOAT)",),
    "negative uses": ("UPDATE experiences SET uses = -1",),
    "unknown op": ("UPDATE experience_events SET op = 'STEAL'",),
    "no bank_meta": ("DROP TABLE bank_meta",),
    "escape characters in text": ("UPDATE experiences SET text = chr(27) || ']0;pwned' || chr(7)",),
}


def crafted_banks(folder: Path, secret_file: Path, seed: int = 0) -> list[tuple[str, Path]]:
    """Crafted banks: every named attack, foreign and non-DuckDB files, damaged copies."""
    import duckdb

    from memory import Experience, ExperienceBank

    folder.mkdir(parents=True, exist_ok=True)

    def real(path: Path) -> Path:
        with ExperienceBank(str(path)) as bank:
            bank.add_many([Experience(id=f"exp-{i:012x}", kind="strategy", task="ph", condition={"initial_ph": 7.0 + i / 10},
                                      payload={"first_g": 0.5}, text=f"add acid slowly {i}", goal_text="bring the beaker to pH 5.0") for i in range(20)])
        return path

    out: list[tuple[str, Path]] = []
    for i, (name, statements) in enumerate(BANK_ATTACKS.items()):
        path = real(folder / f"attack-{i:03d}.duckdb")
        con = duckdb.connect(str(path))
        for statement in statements:
            con.execute(statement.replace("SECRET_FILE", str(secret_file)))
        con.close()
        out.append((f"bank: {name}", path))
    foreign = folder / "foreign.duckdb"
    con = duckdb.connect(str(foreign))
    con.execute("CREATE TABLE orders (id INT)")
    con.close()
    out.append(("foreign DuckDB file", foreign))
    lite = folder / "sqlite.duckdb"
    c = sqlite3.connect(lite)
    c.execute("CREATE TABLE experiences (x)")
    c.commit()
    c.close()
    out.append(("SQLite file", lite))
    (folder / "text.duckdb").write_text("hello\n")
    out.append(("text file", folder / "text.duckdb"))
    rng = random.Random(seed)
    for n in range(6):
        data = bytearray(real(folder / f"damaged-{n}.duckdb").read_bytes())
        if n % 2:
            data = data[: rng.randrange(12, len(data))]
        else:
            for _ in range(16):
                data[rng.randrange(4096, len(data))] ^= 0xFF
        (folder / f"damaged-{n}.duckdb").write_bytes(bytes(data))
        out.append((f"damaged bank {n}", folder / f"damaged-{n}.duckdb"))
    return out
