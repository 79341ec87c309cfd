"""Compare what ``train_all`` wrote with the registered checkpoints, cell by cell.

    .venv/bin/python benchmarks/compare_retrain.py /tmp/retrain

Training is meant to be deterministic: for each cell (``<dir>/<task>_<gripper>.pt``),
printed: its sha256, whether the trunk (every layer and standardization) is bit for bit
the registered one, and the release heads' largest weight and bias difference and both
thresholds. A cell the run has not written yet is named.
"""
from __future__ import annotations

import argparse
import hashlib
from pathlib import Path
from typing import Any

import torch

from forgeplus_control.checkpoints import checkpoint_for

CELLS = (("gear", "franka_hand"), ("gear", "robotiq_2f140"), ("bottle", "franka_hand"), ("bottle", "robotiq_2f140"))
TRUNK_KEYS = ("weights", "biases", "obs_mean", "obs_std", "act_mean", "act_std")


def same(a: Any, b: Any) -> bool:
    """Bit for bit, through the checkpoint's lists and dicts of tensors."""
    if isinstance(a, torch.Tensor):
        return isinstance(b, torch.Tensor) and torch.equal(a, b)
    if isinstance(a, (list, tuple)):
        return isinstance(b, (list, tuple)) and len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    return bool(a == b)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("out", type=Path, help="the --out of train_all")
    args = p.parse_args()
    for task, gripper in CELLS:
        path = args.out / f"{task}_{gripper}.pt"
        if not path.is_file():
            print(f"{task} x {gripper}: not written yet ({path})")
            continue
        registered = torch.load(checkpoint_for(task, gripper), weights_only=False)
        new = torch.load(path, weights_only=False)
        trunk = all(same(registered[k], new[k]) for k in TRUNK_KEYS)
        line = (f"{task} x {gripper}: sha256 {hashlib.sha256(path.read_bytes()).hexdigest()[:12]}, "
                f"trunk {'bit for bit the registered one' if trunk else 'DIFFERS from the registered one'}")
        ha, hb = registered.get("release_head"), new.get("release_head")
        if ha is not None and hb is not None:
            dw = float((torch.as_tensor(ha["weight"]) - torch.as_tensor(hb["weight"])).abs().max())
            line += (f"; head weights differ by at most {dw:.3g}, bias by {abs(ha['bias'] - hb['bias']):.3g}, "
                     f"thresholds {ha['threshold']:.4f} (registered) and {hb['threshold']:.4f}")
        print(line)


if __name__ == "__main__":
    main()
