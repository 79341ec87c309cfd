"""A real HTTP chat server on 127.0.0.1 for the backend tests: it answers
``/chat/completions`` (OpenAI-compatible) and ``/api/chat`` (Ollama) with scripted
replies, and records every request it was sent (with ``t``, its arrival on the
machine-wide ``time.monotonic()`` clock [s])."""
from __future__ import annotations

import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any


class Scripted:
    """One scripted answer: the assistant's content, or a raw status/body, or a delay."""

    def __init__(self, content: str | None = None, *, status: int = 200, body: Any = None,
                 finish_reason: str = "stop", refusal: str | None = None, delay_s: float = 0.0) -> None:
        self.content, self.status, self.body = content, status, body
        self.finish_reason, self.refusal, self.delay_s = finish_reason, refusal, delay_s


class ChatServer:
    def __init__(self) -> None:
        self.script: list[Scripted] = []
        self.requests: list[dict[str, Any]] = []
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args: object) -> None:
                pass

            def do_POST(self) -> None:  # noqa: N802
                arrived = time.monotonic()
                length = int(self.headers.get("Content-Length", 0))
                body = json.loads(self.rfile.read(length) or b"{}")
                server.requests.append({"path": self.path, "body": body, "headers": dict(self.headers), "t": arrived})
                answer = server.script.pop(0) if len(server.script) > 1 else server.script[0]
                if answer.delay_s:
                    time.sleep(answer.delay_s)
                if answer.body is not None or answer.status != 200:
                    payload = json.dumps(answer.body if answer.body is not None else {"error": "scripted"}).encode()
                elif self.path.endswith("/api/chat"):
                    payload = json.dumps({"message": {"role": "assistant", "content": answer.content},
                                          "done": True, "done_reason": answer.finish_reason}).encode()
                else:
                    message: dict[str, Any] = {"role": "assistant", "content": answer.content}
                    if answer.refusal is not None:
                        message = {"role": "assistant", "content": None, "refusal": answer.refusal}
                    payload = json.dumps({"choices": [{"index": 0, "message": message,
                                                       "finish_reason": answer.finish_reason}]}).encode()
                try:
                    self.send_response(answer.status)
                    self.send_header("Content-Type", "application/json")
                    self.send_header("Content-Length", str(len(payload)))
                    self.end_headers()
                    self.wfile.write(payload)
                except (BrokenPipeError, ConnectionResetError):
                    pass  # the client gave up (timeout tests)

        self._httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self._httpd.daemon_threads = True
        self.port = self._httpd.server_address[1]
        self._thread = threading.Thread(target=self._httpd.serve_forever, daemon=True)

    @property
    def base_url(self) -> str:
        return f"http://127.0.0.1:{self.port}/v1"

    @property
    def ollama_url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def __enter__(self) -> ChatServer:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._httpd.shutdown()
        self._httpd.server_close()
