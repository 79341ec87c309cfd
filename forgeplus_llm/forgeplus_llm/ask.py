"""``python -m forgeplus_llm.ask``: one validated slow-layer decision, printed as one JSON line.

    .venv/bin/python -m forgeplus_llm.ask budget --backend reasoned --object-class abs_gear
    .venv/bin/python -m forgeplus_llm.ask budget --backend openai --base-url http://127.0.0.1:8080/v1 \\
        --identity-json '{"name": "spur gear", "material": "ABS", "class": "fragile", "task": "gear"}'
    .venv/bin/python -m forgeplus_llm.ask recovery --backend reasoned --f-max 10 --attempt 2 \\
        --failure hover --previous-json '[["hover", "retract_and_reapproach"]]' \\
        --signature-json '{"peak_axial_N": 0.2, "net_insert_mm": 0.0, "axial_rising": false,
                           "lateral_bias": "none", "contact_persist_ms": 0, "slip_events": 0}'

The exit status is 0 whenever a decision was printed, also when the backend failed and
the safe default was used, or the identity did not say what the part is and the most
fragile class's budget was used (``valid`` false, ``fallback_reason`` says why); 2 for
bad command-line input, an identity that breaks the schema among it (the message names
the field and its valid choices). Backend options come from the command line or from the environment
(FORGEPLUS_LLM_BASE_URL, FORGEPLUS_LLM_MODEL, FORGEPLUS_LLM_TIMEOUT_S, ...); an API key
only from the environment variable named by --api-key-env (never printed).
"""
from __future__ import annotations

import argparse
import json
import logging
import math
import sys
from typing import Any

from forgeplus_control.episode import episode_default
from forgeplus_sim.catalog import ObjectIdentity, load_catalog, object_identity
from forgeplus_sim.config import TASKS
from forgeplus_sim.errors import ForgeplusError
from forgeplus_sim.identity import IDENTITY_FIELDS, parse_identity

from .backends import BACKENDS, make_backend
from .budget import BudgetSetter
from .errors import LlmError
from .recovery import RecoveryRequest, RecoverySelector
from .signature import ForceSignature

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m forgeplus_llm.ask", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="kind", required=True)
    for kind in ("budget", "recovery"):
        s = sub.add_parser(kind)
        s.add_argument("--backend", choices=BACKENDS, default="reasoned")
        s.add_argument("--base-url", default=None)
        s.add_argument("--model", default=None)
        s.add_argument("--timeout-s", type=float, default=None)
        s.add_argument("--retries", type=int, default=None)
        s.add_argument("--max-tokens", type=int, default=None)
        s.add_argument("--api-key-env", default=None, help="name of the environment variable holding the key")
        if kind == "budget":
            s.add_argument("--identity-json", default=None,
                           help=f"the object's identity as a JSON object with the fields {', '.join(IDENTITY_FIELDS)} "
                                "(class: fragile, robust or unknown)")
            s.add_argument("--task", choices=TASKS, default=None, help="the task, if the identity does not state it")
            s.add_argument("--object-class", default=None, help=f"or a catalog class: {', '.join(load_catalog())}")
        else:
            s.add_argument("--signature-json", required=True)
            s.add_argument("--f-max", type=float, required=True, help="the current ceiling [N] (read only)")
            s.add_argument("--attempt", type=int, required=True)
            s.add_argument("--failure", choices=("jam", "hover"), default="jam")
            s.add_argument("--task", default="gear")
            s.add_argument("--k-max", type=int, default=episode_default("k_max"))
            s.add_argument("--previous-json", default="[]", help='earlier attempts: [["hover", "wiggle_search"], ...]')
    return p


def _json_arg(text: str, what: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise LlmError(f"{what} is not valid JSON: {e}") from e


def _identity(args: argparse.Namespace) -> ObjectIdentity:
    if args.object_class is not None:
        return object_identity(args.object_class)
    if args.identity_json is None:
        raise LlmError("give --identity-json or --object-class")
    return parse_identity(_json_arg(args.identity_json, "--identity-json"), task=args.task or "")


def _signature(text: str) -> ForceSignature:
    raw = _json_arg(text, "--signature-json")
    if not isinstance(raw, dict):
        raise LlmError("--signature-json must be a JSON object")
    try:
        return ForceSignature(
            peak_axial_N=float(raw.get("peak_axial_N", 0.0)), net_insert_mm=float(raw.get("net_insert_mm", 0.0)),
            axial_rising=bool(raw.get("axial_rising", False)), lateral_bias=str(raw.get("lateral_bias", "none")),
            contact_persist_ms=float(raw.get("contact_persist_ms", 0.0)), slip_events=int(raw.get("slip_events", 0)),
        )
    except (TypeError, ValueError) as e:
        raise LlmError(f"--signature-json has a field of the wrong type: {e}") from e


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.WARNING, stream=sys.stderr, format="%(levelname)s %(name)s: %(message)s")
    args = _parser().parse_args(argv)
    try:
        options = {k: getattr(args, k) for k in ("base_url", "model", "timeout_s", "retries", "max_tokens", "api_key_env")}
        options = {k: v for k, v in options.items() if v is not None}
        backend = make_backend(args.backend, **options) if args.backend != "reasoned" else make_backend("reasoned")
        if args.kind == "budget":
            out = BudgetSetter(backend).decide(_identity(args)).as_dict()
        else:
            if not (math.isfinite(args.f_max) and args.f_max > 0):
                raise LlmError(f"--f-max must be a positive force in N, got {args.f_max!r}")
            previous = _json_arg(args.previous_json, "--previous-json")
            if not isinstance(previous, list) or not all(isinstance(p, list) and len(p) == 2 for p in previous):
                raise LlmError('--previous-json must be a list of [failure, action] pairs')
            request = RecoveryRequest(args.task, args.failure, args.attempt, args.k_max, args.f_max,
                                      _signature(args.signature_json), tuple((str(a), str(b)) for a, b in previous))
            out = RecoverySelector(backend).select(request).as_dict()
    except ForgeplusError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(json.dumps(out, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
