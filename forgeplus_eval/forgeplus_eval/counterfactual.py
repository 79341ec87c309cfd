"""Counterfactual replay: what each selector would have chosen at every recorded failure.

    .venv/bin/python -m forgeplus_eval.replay results/all/recovery-franka \\
        --counterfactual reasoned rules vision_proxy press_harder [--local-model --limit 40]

For every recovery decision recorded in a bag (the ``ended`` event's decisions, each with
the detector's tick), the failure window is cut from the recorded topics: the wrist force
of ``/forgeplus/wrench`` and the part's height and tilt from ``/forgeplus/part_pose``, over
the detector's window (300 ticks for a hover, 60 for a jam) ending at the detection, never
reaching back past the previous primitive. The window is encoded again by the same
:class:`~forgeplus_llm.signature.SignatureEncoder` and the request (failure, attempt, the
earlier attempts, the ceiling) is put to each selector: an LLM backend through the
budget-free :class:`~forgeplus_llm.recovery.RecoverySelector`, or a baseline.

What the recording cannot give back exactly, and so what differs from the live episode:
the control node's observations carry sensor noise and are not recorded, so the window
here is the recorded (true) wrench and pose; the tilt is the part axis from the vertical
(the bag holds no tool pose; the tool points down during the insertion). The recorded
signature, when the supervisor took the decision, is listed beside the re-encoded one.
"""
from __future__ import annotations

import json
import math
import sys
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from forgeplus_control.episode import episode_default

from .presets import LOCAL_MODEL

__all__ = ["FailurePoint", "failure_points", "ask_selectors", "main", "summary_rows", "SELECTOR_NAMES"]

HOVER_WINDOW_TICKS, JAM_WINDOW_TICKS = 300, 60  # forgeplus_control.detector's defaults
K_MAX: int = episode_default("k_max")  # the episode's attempt limit
SELECTOR_NAMES = ("reasoned", "reasoned_v2", "rules", "vision_proxy", "press_harder", "openai", "ollama")


@dataclass(frozen=True)
class FailurePoint:
    """One recorded decision: where it was, what was seen, what was chosen."""

    bag: str
    cell: str
    seed: int
    task: str
    attempt: int
    failure: str
    tick: int  # the detection's tick of the bag (staging included)
    f_max_n: float
    previous: tuple[tuple[str, str], ...]
    chosen: str
    chosen_by: str
    recorded_signature: str
    signature: Any  # ForceSignature, re-encoded from the bag


def _up_tilt_deg(q: Any) -> float:
    """The angle of the part's z axis from the world's z [deg], from a quaternion (w, x, y, z)."""
    x, y = float(q.x), float(q.y)
    zz = 1.0 - 2.0 * (x * x + y * y)  # the z component of the rotated z axis
    return math.degrees(math.acos(max(-1.0, min(1.0, zz))))


def failure_points(bag: Path) -> list[FailurePoint]:
    """Every recovery decision of one bag, its window re-encoded from the recorded topics."""
    from forgeplus_llm.signature import SignalHistory, SignatureEncoder

    from .bag_read import stamp_ns
    from .replay import read_bag

    d = read_bag(bag, poses_full=True, private=False)  # never the evaluator's records
    started = next((e for name, e in d.events if name == "started"), {})
    result = next((e for name, e in d.events if name == "ended"), {}).get("result", {})
    staging = int(result.get("staging_ticks", 0))
    detections = list(result.get("detections", []))
    ticks = sorted(d.contacts)
    encoder = SignatureEncoder()
    out: list[FailurePoint] = []
    previous: list[tuple[str, str]] = []
    window_floor = ticks[0] if ticks else 0
    for i, dec in enumerate(result.get("decisions", [])):
        det = detections[i] if i < len(detections) else {}
        at = staging + int(det.get("tick", 0))
        n = HOVER_WINDOW_TICKS if dec["failure"] == "hover" else JAM_WINDOW_TICKS
        rows = [t for t in range(max(window_floor, at - n + 1), at + 1) if t in d.contacts]
        force, height, tilt = [], [], []
        for t in rows:
            stamp = stamp_ns(d.contacts[t].header)
            f = d.wrenches.get(stamp)
            pose = d.pose_full.get(stamp)
            force.append([f.x, f.y, f.z] if f is not None else [0.0, 0.0, 0.0])
            height.append(float(pose.position.z) if pose is not None else 0.0)
            tilt.append(_up_tilt_deg(pose.orientation) if pose is not None else 0.0)
        history = SignalHistory(np.array(force).reshape(-1, 3), np.array(height), np.array(tilt))
        slow = dec.get("slow_layer") or {}
        out.append(FailurePoint(
            bag=str(bag), cell=Path(bag).parent.name, seed=int(result.get("seed", -1)),
            task=str(started.get("task", "gear")), attempt=int(dec["attempt"]), failure=str(dec["failure"]),
            tick=at, f_max_n=float(dec.get("f_max_n", started.get("f_max_n", 0.0))), previous=tuple(previous),
            chosen=str(dec["action"]), chosen_by=str(dec.get("source", "")),
            recorded_signature=str(slow.get("signature_text", "")), signature=encoder.encode(history)))
        previous.append((str(dec["failure"]), str(dec["action"])))
        window_floor = at + 1 + int(dec.get("ticks", 0))  # the detector starts afresh after the primitive
    return out


def _llm_selector(name: str, base_url: str | None, model: str | None) -> Any:
    """An LLM backend's selector (stateless: one serves every question of the run)."""
    from forgeplus_llm.backends import make_backend
    from forgeplus_llm.recovery import RecoverySelector

    options: dict[str, Any] = {k: v for k, v in (("base_url", base_url), ("model", model)) if v}
    if name == "openai":
        options["timeout_s"] = 120.0  # the local model takes 3-70 s a decision on 2 cores (presets.py)
    return RecoverySelector(make_backend(name, **options))


def ask_selectors(points: Sequence[FailurePoint], selectors: Sequence[str], base_url: str | None = None,
                  model: str | None = None, limit: dict[str, int] | None = None) -> list[dict[str, Any]]:
    """A row per failure point: what was chosen, and what each selector chooses now
    (``limit``: at most that many points asked of a slow selector, spread evenly over the list; the rest '-')."""
    from forgeplus_llm.baselines import SELECTOR_BASELINES, make_baseline
    from forgeplus_llm.recovery import RecoveryRequest

    llm = {name: _llm_selector(name, base_url, model) for name in selectors if name not in SELECTOR_BASELINES}
    rows: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    cache: dict[tuple[str, str], str] = {}
    picked = {name: _spread(len(points), k) for name, k in (limit or {}).items()}
    for i, p in enumerate(points):
        row: dict[str, Any] = {"bag": f"{p.cell}/{Path(p.bag).name}", "attempt": p.attempt, "failure": p.failure,
                               "f_max_n": p.f_max_n, "chosen": p.chosen, "chosen_by": p.chosen_by,
                               "recorded_signature": p.recorded_signature or "-",
                               "replayed_signature": p.signature.token(p.failure)}
        request = RecoveryRequest(p.task, p.failure, p.attempt, K_MAX, p.f_max_n, p.signature, p.previous)
        for name in selectors:
            if name in picked and i not in picked[name]:
                row[name] = "-"
                continue
            key = (name, repr((request, p.seed if name == "vision_proxy" else 0)))
            if key not in cache:  # the same request asked again: the same answer (a local model is slow)
                selector = llm[name] if name in llm else make_baseline(name, p.seed)  # a baseline: drawn afresh
                cache[key] = str(selector.select(request).action)
            row[name] = cache[key]
        rows.append(row)
        eta = (time.perf_counter() - t0) / (i + 1) * (len(points) - i - 1)
        print(f"counterfactual [{i + 1}/{len(points)}] {row['bag']} attempt {p.attempt} {p.failure}: chosen "
              f"{p.chosen}; " + ", ".join(f"{s} {row[s]}" for s in selectors) + f" | ETA {eta:.0f} s",
              file=sys.stderr, flush=True)
    return rows


def _spread(n: int, k: int) -> set[int]:
    """``k`` of the indices 0..n-1, evenly spaced (all of them if k >= n)."""
    return set(range(n)) if k >= n or k <= 0 else {int(round(x)) for x in np.linspace(0, n - 1, k)}


def summary_rows(rows: Sequence[dict[str, Any]], selectors: Sequence[str]) -> list[dict[str, Any]]:
    """The selector x failure table: each selector's actions per failure kind, and how often it
    agreed with what was chosen in the episode."""
    out = []
    for name in ("chosen", *selectors):
        for failure in sorted({r["failure"] for r in rows}):
            asked = [r for r in rows if r["failure"] == failure and r[name] != "-"]
            if not asked:
                continue
            counts = Counter(r[name] for r in asked)
            out.append({"selector": name, "failure": failure, "asked": len(asked),
                        "actions": " ".join(f"{a}:{k}" for a, k in sorted(counts.items())),
                        "regrasp_share": round(counts.get("regrasp", 0) / len(asked), 3),
                        "same_as_chosen": sum(r[name] == r["chosen"] for r in asked)})
    return out


def main(argv: list[str] | None = None) -> int:
    """``replay --counterfactual`` (the same command line), in a process of its own."""
    from .replay import find_bags, parser
    from .tables import write_tables

    args = parser().parse_args(argv)
    bags = find_bags(args.folders)
    out = args.out or args.folders[0]
    selectors = list(args.counterfactual or [])
    bad = [s for s in selectors if s not in SELECTOR_NAMES]
    if bad:
        print(f"error: unknown selector {bad[0]!r}; valid: {', '.join(SELECTOR_NAMES)}", file=sys.stderr)
        return 2
    points = [pt for bag in bags for pt in failure_points(bag)]
    if not points:
        print(f"error: no recorded failure in {len(bags)} bag(s)", file=sys.stderr)
        return 2
    limit = {s: args.limit for s in ("openai", "ollama")} if args.limit else None

    def run(base_url: str | None, model: str | None) -> list[dict[str, Any]]:
        return ask_selectors(points, selectors, base_url, model, limit)

    if args.local_model:
        from forgeplus_llm.local_server import LocalServer

        selectors.append("openai")
        with LocalServer() as server:
            rows = run(server.base_url, LOCAL_MODEL)
    else:
        rows = run(args.base_url, args.model)
    summary = summary_rows(rows, selectors)
    out.mkdir(parents=True, exist_ok=True)
    (out / "counterfactual.json").write_text(json.dumps({"selectors": selectors, "limit": args.limit,
                                                         "summary": summary, "failures": rows}, indent=1))
    columns = ["bag", "attempt", "failure", "f_max_n", "chosen", "chosen_by", *selectors, "replayed_signature",
               "recorded_signature"]
    write_tables(out, "counterfactual_failures", columns, rows)
    lines = write_tables(out, "counterfactual", ["selector", "failure", "asked", "actions", "regrasp_share",
                                                 "same_as_chosen"], summary,
                         preamble=f"{len(rows)} recorded failure(s) in {len(bags)} bag(s); each re-encoded from the "
                                  "recorded wrench and part pose and put to each selector"
                                  + (f" (an LLM server asked {args.limit} of them, spread evenly)" if args.limit else "")
                                  + ". Per failure: counterfactual_failures.md.")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
