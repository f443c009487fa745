"""The LLM API key never leaves the process: not in the recording, the bank, the JSON, the
console's output or a log. A real LLM trial against the project's local model server, then a
grep of every artefact it left (decoded: MCAP chunks are compressed, so raw bytes would hide it)."""

from __future__ import annotations

import json
from pathlib import Path

import duckdb
from cli_testkit import no_traceback
from mcap.reader import make_reader

KEY = "sk-labconsole-test-9d1f04a7c3b2"


def _recording_text(path: Path) -> str:
    """Every attachment, metadata record and message of a recording, decoded."""
    parts = []
    with open(path, "rb") as f:
        reader = make_reader(f)
        for attachment in reader.iter_attachments():
            parts.append(attachment.name + attachment.data.decode("utf-8", "replace"))
        for metadata in reader.iter_metadata():
            parts.append(json.dumps(metadata.metadata))
        for _, channel, message in reader.iter_messages():
            parts.append(channel.topic + message.data.decode("utf-8", "replace"))
    return "\n".join(parts)


def _bank_text(path: Path) -> str:
    con = duckdb.connect(str(path), read_only=True)
    try:
        tables = [t for (t,) in con.execute("SELECT table_name FROM duckdb_tables()").fetchall()]
        return "\n".join(repr(con.execute(f'SELECT * FROM "{t}"').fetchall()) for t in tables)
    finally:
        con.close()


def test_the_api_key_is_in_no_artefact_of_an_llm_trial(labconsole, cli_env, server_url, tmp_path):
    env = {**cli_env, "LAB_TEST_KEY": KEY}
    r = labconsole("run", "--headless", "--json", "--policy", "llm", "--llm-base-url", server_url, "--llm-model", "smollm2",
                   "--llm-api-key-env", "LAB_TEST_KEY", "--max-steps", "2", "--no-camera-events",
                   "--memory", "bank.duckdb", "--record", "rec.mcap", env=env, timeout=600)
    no_traceback(r)
    assert r.rc in (0, 3), r.text[-2000:]
    recording, bank = tmp_path / "rec.mcap", tmp_path / "bank.duckdb"
    artefacts = {"stdout": r.out, "stderr": r.err, "recording": _recording_text(recording), "bank": _bank_text(bank)}
    assert "run_config.json" in artefacts["recording"] and server_url in artefacts["recording"]  # the config is there, without its key
    for path in tmp_path.rglob("*"):  # logs, WAL, anything else the run left
        if path.is_file() and path not in (recording, bank):
            artefacts[str(path)] = path.read_bytes().decode("utf-8", "replace")
    leaked = [name for name, text in artefacts.items() if KEY in text]
    assert not leaked, f"the API key is written into {leaked}"
