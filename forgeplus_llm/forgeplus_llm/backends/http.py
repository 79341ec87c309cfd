"""``openai`` and ``ollama``: chat servers over HTTP (httpx).

``openai`` speaks the OpenAI-compatible ``/chat/completions`` (hosted APIs, vLLM,
llama.cpp's ``llama-server``, Ollama's compatible endpoint) and asks for structured
output with ``response_format: {"type": "json_schema", ...}``; ``ollama`` speaks
Ollama's native ``/api/chat`` with the schema in ``format``. Timeouts and a bounded
number of retries (on connection errors, timeouts and 5xx); a reply cut off by the
token limit or a refusal is an error, not a reply. The API key is read from the
environment variable named by ``api_key_env`` and is never logged or recorded.

The retry loop is written here because httpx's own (``HTTPTransport(retries=N)``) retries
a failed connection only, not a read timeout or a 5xx of a loaded model server; the loop
is that whole policy (backing off 0.25 s, doubling, at most 1 s). A call with a
``deadline`` fits inside it: each attempt's timeouts are cut to the time left, the reply
is read in chunks and dropped at the deadline, and an attempt (a retry, or the first) is
not sent when less than :data:`MIN_ATTEMPT_S` would be left after its backoff; when the
whole configured time (:attr:`HttpSettings.total_s`) does not fit the first deadline it is
given, a warning says so once. The ``FORGEPLUS_LLM_*``
fallbacks of :meth:`HttpSettings.from_options` are five names read once: the library for
it (pydantic-settings) is not worth a dependency.
"""
from __future__ import annotations

import json
import logging
import math
import os
import time
from dataclasses import dataclass, fields
from typing import Any

import httpx

from ..errors import BackendError, LlmError
from ..prompts import Prompt

__all__ = ["MIN_ATTEMPT_S", "HttpSettings", "HttpBackend", "backoff_s"]

log = logging.getLogger(__name__)

_DEFAULT_URL = {"openai": "http://127.0.0.1:8080/v1", "ollama": "http://127.0.0.1:11434"}
MIN_ATTEMPT_S = 0.05  # an attempt with less time than this before the deadline is not sent [s]


def backoff_s(attempt: int) -> float:
    """The wait before attempt ``attempt`` (0-based; none before the first) [s]."""
    return 0.0 if attempt <= 0 else min(0.25 * 2 ** (attempt - 1), 1.0)


@dataclass(frozen=True)
class HttpSettings:
    api: str = "openai"  # "openai" or "ollama"
    base_url: str = ""
    model: str = "default"
    timeout_s: float = 10.0  # per request, connect and read
    retries: int = 1  # extra attempts after the first, on transient errors only
    max_tokens: int = 256
    temperature: float = 0.0
    api_key_env: str = "FORGEPLUS_LLM_API_KEY"

    def __post_init__(self) -> None:
        if self.api not in _DEFAULT_URL:
            raise LlmError(f"unknown HTTP api {self.api!r}; valid: {', '.join(_DEFAULT_URL)}")
        if not self.base_url:
            object.__setattr__(self, "base_url", _DEFAULT_URL[self.api])
        if not (math.isfinite(self.timeout_s) and self.timeout_s > 0):
            raise LlmError(f"timeout_s must be a positive time in s, got {self.timeout_s!r}")
        if not 0 <= self.retries <= 5:
            raise LlmError(f"retries must be 0..5, got {self.retries!r}")

    @property
    def total_s(self) -> float:
        """The longest a call can take without a deadline: every attempt's timeout and the
        backoffs between them [s]."""
        attempts = self.retries + 1
        return self.timeout_s * attempts + sum(backoff_s(a) for a in range(attempts))

    @classmethod
    def from_options(cls, **options: Any) -> HttpSettings:
        """Settings from keyword options, falling back to FORGEPLUS_LLM_* environment variables."""
        known = {f.name: f for f in fields(cls)}
        unknown = set(options) - set(known)
        if unknown:
            raise LlmError(f"unknown backend option(s) {', '.join(sorted(unknown))}; valid: {', '.join(known)}")
        values: dict[str, Any] = {}
        for name, f in known.items():
            value = options.get(name)
            if value is None:
                env = os.environ.get(f"FORGEPLUS_LLM_{name.upper()}")
                if env is None or name == "api":
                    continue
                value = env
            kind: Any = type(f.default)  # every field has a default: int, float or str
            values[name] = kind(value) if not isinstance(f.default, str) else str(value)
        return cls(**values)


class HttpBackend:
    """One chat server; :meth:`complete` returns the reply text or raises BackendError."""

    def __init__(self, settings: HttpSettings, transport: httpx.BaseTransport | None = None) -> None:
        self.settings = settings
        self.name = settings.api
        headers = {"Content-Type": "application/json"}
        key = os.environ.get(settings.api_key_env, "")
        if key:
            headers["Authorization"] = f"Bearer {key}"
        self._client = httpx.Client(base_url=settings.base_url.rstrip("/"), headers=headers,
                                    timeout=httpx.Timeout(settings.timeout_s), transport=transport, trust_env=False)
        self._warned_fit = False

    def close(self) -> None:
        self._client.close()

    def describe(self) -> dict[str, object]:
        """What a record may say about this backend (never the key)."""
        s = self.settings
        return {"api": s.api, "base_url": s.base_url, "model": s.model, "timeout_s": s.timeout_s, "retries": s.retries}

    def complete(self, prompt: Prompt, schema: dict[str, Any], schema_name: str, *,
                 deadline: float | None = None) -> str:
        s = self.settings
        if s.api == "openai":
            path = "/chat/completions"
            body: dict[str, Any] = {
                "model": s.model, "messages": prompt.messages(), "temperature": s.temperature,
                "max_tokens": s.max_tokens, "stream": False,
                "response_format": {"type": "json_schema",
                                    "json_schema": {"name": schema_name, "strict": True, "schema": schema}},
            }
        else:
            path = "/api/chat"
            body = {"model": s.model, "messages": prompt.messages(), "stream": False, "format": schema,
                    "options": {"temperature": s.temperature, "num_predict": s.max_tokens}}
        reply = self._post(path, body, deadline)
        return _reply_text(reply, s.api)

    def _post(self, path: str, body: dict[str, Any], deadline: float | None = None) -> dict[str, Any]:
        s = self.settings
        attempts = s.retries + 1
        if deadline is not None:
            self._warn_if_unfit(deadline - time.monotonic())
        last, sent = "", 0
        for attempt in range(attempts):
            timeout = s.timeout_s
            if deadline is not None:
                left = deadline - time.monotonic() - backoff_s(attempt)
                if left < MIN_ATTEMPT_S:
                    last = last or "no time left before the deadline"
                    break
                timeout = min(timeout, left)
            time.sleep(backoff_s(attempt))
            sent += 1
            try:
                status, data = self._send(path, body, timeout, deadline)
            except httpx.TimeoutException:
                last = f"no reply within {timeout:.3g} s"
                continue
            except httpx.HTTPError as e:
                last = f"{type(e).__name__}: {e}"
                continue
            if status >= 500:
                last = f"HTTP {status}"
                continue
            if status != 200:
                raise BackendError(f"HTTP {status}: {data[:200].decode(errors='replace')}")
            try:
                answer: dict[str, Any] = json.loads(data)
                return answer
            except json.JSONDecodeError as e:
                raise BackendError(f"the server's response is not JSON: {e}") from e
        cut = f" (of {attempts}, the deadline cut the rest)" if sent < attempts else ""
        log.warning("%s backend at %s: %s after %d attempt(s)%s", self.name, s.base_url, last, sent, cut)
        raise BackendError(f"{last} after {sent} attempt(s){cut}")

    def _send(self, path: str, body: dict[str, Any], timeout_s: float, deadline: float | None) -> tuple[int, bytes]:
        """One POST: its status and body. Connecting, sending and each read wait at most
        ``timeout_s``; the body is read in chunks, and one still coming at ``deadline`` is a timeout."""
        with self._client.stream("POST", path, json=body, timeout=httpx.Timeout(timeout_s)) as r:
            chunks = []
            for chunk in r.iter_bytes():
                chunks.append(chunk)
                if deadline is not None and time.monotonic() > deadline:
                    raise httpx.ReadTimeout("the reply was still coming at the deadline", request=r.request)
            return r.status_code, b"".join(chunks)

    def _warn_if_unfit(self, within_s: float) -> None:
        s = self.settings
        if self._warned_fit or s.total_s <= within_s:
            return
        self._warned_fit = True
        log.warning("%s backend at %s: timeout %g s x %d attempt(s) + backoff = %g s does not fit the %.3g s left "
                    "before the deadline of a call: each attempt is cut to the time left, and one with no time left "
                    "is not sent (said once)", self.name, s.base_url, s.timeout_s, s.retries + 1, s.total_s, within_s)


def _reply_text(reply: dict[str, Any], api: str) -> str:
    try:
        if api == "openai":
            choice = reply["choices"][0]
            message = choice["message"]
            finish = choice.get("finish_reason")
        else:
            message = reply["message"]
            finish = reply.get("done_reason")
    except (KeyError, IndexError, TypeError) as e:
        raise BackendError(f"unexpected response shape: {str(reply)[:200]}") from e
    if message.get("refusal"):
        raise BackendError(f"the model refused: {str(message['refusal'])[:200]}")
    if finish == "length":
        raise BackendError("the reply was cut off by the token limit")
    content = message.get("content")
    if not isinstance(content, str) or not content.strip():
        raise BackendError("the reply has no content")
    return content
