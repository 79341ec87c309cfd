"""Compare what ``train_all`` wrote with the registered checkpoints, cell by cell.

    .venv/bin/python benchmarks/compare_retrain.py /tmp/retrain

Training is meant to be deterministic: for each cell (``<dir>/<task>_<gripper>.pt``),
printed: its sha256, whether the trunk (every layer and standardization) is bit for bit
the registered one, and the release heads' largest weight and bias difference and both
thresholds. A cell the run has not written yet is named.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from forgeplus_control.checkpoint import load_checkpoint
from forgeplus_control.checkpoints import checkpoint_for
from forgeplus_control.model import MlpPolicy

CELLS = (("gear", "franka_hand"), ("gear", "robotiq_2f140"), ("bottle", "franka_hand"), ("bottle", "robotiq_2f140"))


def same_trunk(a: MlpPolicy, b: MlpPolicy) -> bool:
    """Every layer and standardization bit for bit."""
    arrays = [(x, y) for xs, ys in ((a.weights, b.weights), (a.biases, b.biases)) for x, y in zip(xs, ys)]
    arrays += [(getattr(a, k), getattr(b, k)) for k in ("obs_mean", "obs_std", "act_mean", "act_std")]
    return len(a.weights) == len(b.weights) and all(np.array_equal(x, y) for x, y in arrays)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("out", type=Path, help="the --out of train_all")
    args = p.parse_args()
    for task, gripper in CELLS:
        path = args.out / f"{task}_{gripper}.pt"
        if not path.is_file():
            print(f"{task} x {gripper}: not written yet ({path})")
            continue
        registered, new = load_checkpoint(checkpoint_for(task, gripper)), load_checkpoint(path)
        line = (f"{task} x {gripper}: sha256 {new.sha256[:12]}, trunk "
                f"{'bit for bit the registered one' if same_trunk(registered, new) else 'DIFFERS from the registered one'}")
        ha, hb = registered.release_head, new.release_head
        if ha is not None and hb is not None:
            line += (f"; head weights differ by at most {float(np.abs(ha.weight - hb.weight).max()):.3g}, "
                     f"bias by {abs(ha.bias - hb.bias):.3g}, thresholds {ha.threshold:.4f} (registered) and "
                     f"{hb.threshold:.4f}")
        print(line)


if __name__ == "__main__":
    main()
