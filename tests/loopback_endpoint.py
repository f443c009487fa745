"""A scripted OpenAI-compatible chat endpoint on 127.0.0.1, for tests that need a server the
model's client really talks to (HTTP, JSON, usage) without a model behind it."""

from __future__ import annotations

import json
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any, Callable


class LoopbackEndpoint:
    """Serves every POST: its JSON body goes to ``answer(body, path)``, whose dict is the reply.

    ``requests`` keeps each body in order; ``url`` is the base URL (``.../v1``); ``close`` is
    safe to call twice (a test may close it early: no endpoint from there on).
    """

    def __init__(self, answer: Callable[[dict[str, Any], str], dict[str, Any]]) -> None:
        self.answer = answer
        self.requests: list[dict[str, Any]] = []
        endpoint = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *a: Any) -> None:
                pass

            def do_POST(self) -> None:
                body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
                endpoint.requests.append(body)
                data = json.dumps(endpoint.answer(body, self.path)).encode()
                self.send_response(200)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

        self.httpd: ThreadingHTTPServer | None = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/v1"
        threading.Thread(target=self.httpd.serve_forever, daemon=True).start()

    def close(self) -> None:
        if self.httpd is not None:
            self.httpd.shutdown()
            self.httpd.server_close()
            self.httpd = None
