"""The ``--llm-*`` options every command that runs trials takes (run, evolve, fleet, reproduce).

One group of flags, one way to turn them into the LLM policy's settings (``RunSpec.llm``), and
one way to open and close the run's cassette (``--llm-record FILE`` / ``--llm-replay FILE``).
"""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any

from agents.policies.cassette import Cassette, CassetteError


def add_llm_arguments(p: argparse.ArgumentParser) -> None:
    """The LLM policy's endpoint, its settings and the run's cassette."""
    g = p.add_argument_group("LLM policy (any OpenAI-compatible chat-completions endpoint; docs/agents.md)")
    g.add_argument("--llm-base-url", default=os.environ.get("LABCONSOLE_LLM_BASE_URL", "http://127.0.0.1:8080/v1"),
                   help="base URL (default $LABCONSOLE_LLM_BASE_URL or http://127.0.0.1:8080/v1; `labconsole llm serve` prints one)")
    g.add_argument("--llm-model", default=os.environ.get("LABCONSOLE_LLM_MODEL", "default"), help="model name (default $LABCONSOLE_LLM_MODEL)")
    g.add_argument("--llm-api-key-env", default="OPENAI_API_KEY", help="environment variable that holds the API key (default OPENAI_API_KEY)")
    g.add_argument("--llm-timeout", type=float, default=60.0, help="seconds per request, its retries included (default 60)")
    g.add_argument("--llm-mode", choices=["auto", "tools", "json"], default="auto",
                   help="tool calls, JSON mode, or tools falling back to JSON when the server has none (default auto)")
    g.add_argument("--llm-context", type=int, default=4096, metavar="TOKENS",
                   help="the model's context window: each step's prompt is cut to fit it less the reply (default 4096)")
    g.add_argument("--llm-record", metavar="FILE", default=None,
                   help="record every model request and reply of the run into this cassette file (never replaced)")
    g.add_argument("--llm-replay", metavar="FILE", default=None,
                   help="re-run from a cassette with no endpoint: a request that differs from the recorded one stops the run and names the difference")


def llm_from_args(args: argparse.Namespace) -> dict[str, Any]:
    """The LLM policy's settings the flags give (``RunSpec.llm``), the key read from its variable."""
    from labconsole.session import llm_endpoint

    if args.llm_context < 512:
        raise ValueError(f"--llm-context must be at least 512 tokens, not {args.llm_context}")
    return llm_endpoint(args.llm_base_url, args.llm_model, api_key_env=args.llm_api_key_env, timeout_s=args.llm_timeout,
                        mode=args.llm_mode, context_tokens=args.llm_context)


def open_cassette(args: argparse.Namespace) -> Cassette | None:
    """The run's cassette (None without --llm-record/--llm-replay). Raises ``ValueError`` (a
    usage error) or ``CassetteError`` (a file that cannot be used), each saying what to do."""
    record, replay = getattr(args, "llm_record", None), getattr(args, "llm_replay", None)
    if record and replay:
        raise ValueError("--llm-record and --llm-replay exclude each other: record a run, then replay it")
    if record:
        return Cassette.record(record)
    if replay:
        return Cassette.replay(replay)
    return None


def close_cassette(cassette: Cassette | None, prog: str) -> int:
    """Save a recording, or check that a replay asked for everything recorded; 0, or 1 with
    the reason on stderr."""
    if cassette is None:
        return 0
    try:
        if cassette.mode == "record":
            cassette.save()
            print(f"{prog}: recorded {cassette.requests()} model requests into {cassette.path}", file=sys.stderr)
        else:
            cassette.check_played()
            print(f"{prog}: replayed {cassette.requests()} model requests from {cassette.path}, none asked anew", file=sys.stderr)
    except (CassetteError, OSError) as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 1
    return 0
