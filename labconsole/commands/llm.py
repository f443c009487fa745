"""``labconsole llm serve``: a bundled local model as an OpenAI-compatible endpoint.

    labconsole llm serve --model gemma3 --port 8080
    labconsole run --policy llm --llm-base-url http://127.0.0.1:8080/v1 --llm-model gemma3

The server (llama.cpp, ``agents.policies.local_model``) listens on 127.0.0.1 only, prints its
base URL on stdout once it answers, and runs until stopped (Ctrl-C, SIGTERM).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
from typing import Any

from labconsole.commands._errors import EXIT_ERROR, EXIT_USAGE, usage


def register(subparsers: Any) -> None:
    from agents.policies.local_model import MODELS

    p = subparsers.add_parser("llm", help="the bundled local models: serve one as an OpenAI-compatible endpoint",
                              description="Tools for the LLM policy's endpoints.")
    sub = p.add_subparsers(dest="llm_command", metavar="COMMAND")
    p.set_defaults(func=lambda args: usage(p))
    serve = sub.add_parser(
        "serve", help="serve a bundled local model on 127.0.0.1 until stopped",
        description="Serve a bundled local model (llama.cpp) as an OpenAI-compatible chat endpoint on 127.0.0.1 only. The base URL "
                    "goes to stdout once the model answers; the server runs until Ctrl-C or SIGTERM. Models: "
                    + "; ".join(f"{m.name}: {m.title} (package {m.package})" for m in MODELS.values()) + ".",
        epilog="exit codes: 0 stopped; 1 the model or the server is not available (the message says what to install); 2 a bad argument")
    serve.add_argument("--model", choices=sorted(MODELS), default="smollm2", help="which model (default smollm2)")
    serve.add_argument("--port", type=int, default=0, help="port on 127.0.0.1 (default: a free one, printed)")
    serve.add_argument("--threads", type=int, default=max(1, min(4, os.cpu_count() or 1)), help="CPU threads (default: up to 4)")
    serve.add_argument("--ctx", type=int, default=4096, metavar="TOKENS", help="the server's context window, tokens (default 4096)")
    serve.add_argument("--verbose", action="store_true", help="the server's log of every request on stderr (default: warnings and errors)")
    serve.set_defaults(func=handle_serve)


def handle_serve(args: argparse.Namespace) -> int:
    from agents.policies.local_model import LocalModelUnavailable, local_model, local_model_server

    if not 0 <= args.port <= 65535:
        print(f"labconsole llm serve: --port must be 0..65535 (0: a free one), not {args.port}", file=sys.stderr)
        return EXIT_USAGE
    if args.threads < 1 or args.ctx < 512:
        print("labconsole llm serve: --threads must be at least 1 and --ctx at least 512", file=sys.stderr)
        return EXIT_USAGE
    model = local_model(args.model)
    stop = threading.Event()
    previous = signal.signal(signal.SIGTERM, lambda *_: stop.set())
    print(f"labconsole llm serve: loading {model.title} ...", file=sys.stderr, flush=True)
    try:
        with local_model_server(model.name, port=args.port, threads=args.threads, n_ctx=args.ctx, verbose=args.verbose) as base_url:
            print(base_url, flush=True)
            print(f"labconsole llm serve: {model.title} at {base_url} (127.0.0.1 only); use --llm-base-url {base_url} --llm-model {model.name}; "
                  "Ctrl-C stops it", file=sys.stderr, flush=True)
            try:
                while not stop.wait(0.5):
                    pass
            except KeyboardInterrupt:
                pass
    except LocalModelUnavailable as exc:
        print(f"labconsole llm serve: {exc}", file=sys.stderr)
        return EXIT_ERROR
    finally:
        signal.signal(signal.SIGTERM, previous)
    print("labconsole llm serve: stopped", file=sys.stderr)
    return 0
