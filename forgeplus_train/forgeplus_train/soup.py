"""Weight soups: two checkpoints of one basin, interpolated layer by layer (FORGE-plus,
sec. 5: the unified checkpoint ``0.15 bc3 + 0.85 bc7``).

The two networks must share their layers' shapes and should share a lineage (one
warm-started from the other: :mod:`forgeplus_train.train_bc` warm-starts every round
from the last, so any two rounds of a run qualify). Their standardizations differ from
round to round, so ``a`` is first re-expressed in ``b``'s (the same function,
:meth:`~forgeplus_control.policy.MlpPolicy.restandardized`) and then ``alpha x a +
(1 - alpha) x b`` is taken of every weight and bias.

``python -m forgeplus_train.soup A B`` sweeps ``alpha`` on clean episodes of every class
of the task and every flow it was trained on (a 2F-140 soup chosen on pinned episodes alone
timed out 3 of 64 table picks), at its class budget, on validation seeds (300000 on: neither training nor
evaluation seeds, so that the gates on 7200 on judge the choice without having made it),
writes each soup and ``sweep.json`` (alpha against each class's seated and broken counts)
under ``--out``, and the best-scoring soup (seats minus three per break; ties: the lowest
joint force tails, each class's peak p95 over its budget summed, as the paper chose its
alpha) as ``<task>_<gripper>.pt`` with a manifest that records the sweep
and the choice.

    .venv/bin/python -m forgeplus_train.soup /tmp/final/gear_franka_hand.round3.pt \\
        /tmp/final/gear_franka_hand.round7.pt --alphas 0 0.15 0.5 0.85 1 --episodes 12 --out /tmp/soup
"""
from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from forgeplus_control.checkpoint import load_checkpoint, save_checkpoint
from forgeplus_control.errors import PolicyError
from forgeplus_control.model import MlpPolicy

from forgeplus_eval.provenance import code_version, machine

__all__ = ["main", "soup"]


def soup(a: MlpPolicy, b: MlpPolicy, alpha: float) -> MlpPolicy:
    """``alpha x a + (1 - alpha) x b``, in ``b``'s standardization (``alpha`` in [0, 1])."""
    if not 0.0 <= alpha <= 1.0:
        raise PolicyError(f"a soup's alpha is in [0, 1], got {alpha}")
    shapes_a, shapes_b = [w.shape for w in a.weights], [w.shape for w in b.weights]
    if shapes_a != shapes_b:
        raise PolicyError(f"a soup needs two networks of the same layers: {shapes_a} vs {shapes_b}")
    fa = a.restandardized(b.obs_mean, b.obs_std, b.act_mean, b.act_std)
    def mix(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        out: np.ndarray = alpha * x + (1.0 - alpha) * y
        return out

    meta = dict(b.meta) | {"trained": f"weight soup {alpha:g} x {_name(a)} + {1.0 - alpha:g} x {_name(b)}",
                           "soup": {"alpha": alpha, "a": _name(a), "b": _name(b)}}
    return MlpPolicy([mix(x, y) for x, y in zip(fa.weights, b.weights)],
                     [mix(x, y) for x, y in zip(fa.biases, b.biases)],
                     b.obs_mean.copy(), b.obs_std.copy(), b.act_mean.copy(), b.act_std.copy(), meta)


def _force_tails(check: dict[str, dict[str, float]]) -> float:
    """The joint force tails of a validation: each class's peak p95 over its budget, summed
    (the paper chose its soup's alpha by them)."""
    return sum(float(v["peak_p95_n"]) / float(v["f_max_n"]) for v in check.values())


def _name(p: MlpPolicy) -> str:
    return f"{Path(p.path).name} ({p.sha256[:12]})" if p.path else str(p.meta.get("trained", "unnamed"))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m forgeplus_train.soup", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("a", type=Path, help="checkpoint weighted by alpha")
    p.add_argument("b", type=Path, help="checkpoint weighted by 1 - alpha (its standardization and manifest are kept)")
    p.add_argument("--alphas", type=float, nargs="+", default=[0.0, 0.15, 0.3, 0.5, 0.7, 0.85, 1.0])
    p.add_argument("--episodes", type=int, default=12, help="clean episodes per class, flow and alpha")
    p.add_argument("--seed", type=int, default=300_000, help="first validation seed")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    try:
        a, b = load_checkpoint(args.a), load_checkpoint(args.b)
        if any(not 0.0 <= x <= 1.0 for x in args.alphas) or args.episodes < 1:
            raise PolicyError("--alphas are in [0, 1] and --episodes is at least 1")
        return _sweep(a, b, args)
    except PolicyError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


def _sweep(a: MlpPolicy, b: MlpPolicy, args: argparse.Namespace) -> int:
    from forgeplus_control.checkpoints import manifest
    from .plan import TrainingPlan
    from .validation import score, validate

    meta = manifest(args.b)
    plan = TrainingPlan(task=meta["plan"]["task"], gripper=meta["plan"]["gripper"],
                        object_classes=tuple(meta["plan"]["object_classes"]))
    args.out.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    for k, alpha in enumerate(args.alphas):
        mixed = soup(a, b, alpha)
        path = save_checkpoint(mixed, args.out / f"soup_{alpha:g}.pt")
        check = validate(mixed, plan, args.episodes, args.seed, flows=tuple(meta["plan"]["flows"]))
        rows.append({"alpha": alpha, "checkpoint": str(path), "validation": check, "score": score(check)})
        (args.out / "sweep.json").write_text(json.dumps({"a": str(args.a), "b": str(args.b), "seed": args.seed,
                                                          "episodes": args.episodes, "rows": rows}, indent=1))
        eta = (time.perf_counter() - t0) / (k + 1) * (len(args.alphas) - k - 1)
        print(f"alpha {alpha:g}: " + ", ".join(f"{c} {v['seated']}/{v['episodes']} seated {v['broken']} broken "
                                              f"{v['bad_releases']} bad releases, peak p95 {v['peak_p95_n']} N"
                                              for c, v in check.items()) + f"; ETA {eta:.0f} s", flush=True)
    best = max(rows, key=lambda r: (r["score"], -_force_tails(r["validation"])))
    chosen = load_checkpoint(best["checkpoint"])
    target = save_checkpoint(chosen, args.out / f"{plan.task}_{plan.gripper}.pt")
    meta["soup"] = {"a": str(args.a), "b": str(args.b), "sweep": rows, "alpha": best["alpha"], "code": code_version(),
                    "machine": machine(),
                    "chosen_by": "seats - 3 x breaks on the validation seeds; ties: the lowest joint force "
                                 "tails (sum over classes of peak p95 / F_max)"}
    meta["sha256"] = hashlib.sha256(target.read_bytes()).hexdigest()
    target.with_suffix(".json").write_text(json.dumps(meta, indent=1))
    print(f"chose alpha {best['alpha']:g}: {target} (register it with python -m forgeplus_control.checkpoints "
          f"register {target})", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
