"""Text-only LLM backends behind one interface, selected by name.

A backend turns a :class:`~forgeplus_llm.prompts.Prompt` and the reply's JSON schema
into the raw reply text, or raises :class:`~forgeplus_llm.errors.BackendError`. It
never validates: the budget setter and the recovery selector always do that.

``deadline`` is the :func:`time.monotonic` time [s] by which the reply is due (None: no
limit): a backend that waits on anything returns or raises by then, and sends nothing after it.
"""
from __future__ import annotations

from typing import Any, Protocol

from ..errors import LlmError
from ..prompts import Prompt

__all__ = ["Backend", "BACKENDS", "make_backend"]


class Backend(Protocol):
    name: str

    def complete(self, prompt: Prompt, schema: dict[str, Any], schema_name: str, *,
                 deadline: float | None = None) -> str: ...


# the deterministic chains: ``reasoned`` (the chain as the paper's CI backend was written) and
# ``reasoned_v2`` (revised from what the signature showed the oracle, docs/findings-recovery.md section 4)
BACKENDS: tuple[str, ...] = ("reasoned", "reasoned_v2", "openai", "ollama")


def make_backend(name: str, **options: Any) -> Backend:
    """The backend called ``name``; ``options`` are its settings (base_url, model, ...)."""
    if name == "reasoned":  # no settings: options for a server are ignored
        from .reasoned import ReasonedBackend

        return ReasonedBackend()
    if name == "reasoned_v2":
        from .reasoned_v2 import ReasonedV2Backend

        return ReasonedV2Backend()
    if name in ("openai", "ollama"):
        from .http import HttpBackend, HttpSettings

        return HttpBackend(HttpSettings.from_options(api="openai" if name == "openai" else "ollama", **options))
    raise LlmError(f"unknown backend {name!r}; valid backends: {', '.join(BACKENDS)}")
