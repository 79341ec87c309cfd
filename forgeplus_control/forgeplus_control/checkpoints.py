"""The registry of committed learned-skill checkpoints: one per task x gripper.

A registered checkpoint lives in this package's ``data/checkpoints/`` as
``<task>_<gripper>.pt`` (a :data:`~forgeplus_control.policy.CHECKPOINT_FORMAT` file) with
its manifest ``<task>_<gripper>.json``: what :mod:`forgeplus_train.train_bc` wrote (the
training plan with its ``F_cmd`` range, classes, flows and seeds; every round's data and
losses), the file's sha256, and the network's outputs on four fixed inputs (the
regression test recomputes them). ``--policy learned``, the default of the gate, the
sweep, the control node and the graph, is the registered checkpoint of the cell.

    .venv/bin/python -m forgeplus_control.checkpoints list
    .venv/bin/python -m forgeplus_control.checkpoints register /tmp/train1/gear_franka_hand.pt
"""
from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import sys
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from .checkpoint import load_checkpoint
from .errors import PolicyError
from .model import MlpPolicy

__all__ = ["checkpoint_dir", "checkpoint_for", "manifest", "register", "registered", "regression_inputs"]


def checkpoint_dir() -> Path:
    """The folder of the registered checkpoints (inside the installed package)."""
    return Path(str(resources.files(__package__).joinpath("data/checkpoints")))


def registered(folder: Path | None = None) -> dict[tuple[str, str], Path]:
    """Every registered checkpoint by (task, gripper) (in ``folder``, default the package's)."""
    out: dict[tuple[str, str], Path] = {}
    folder = checkpoint_dir() if folder is None else Path(folder)
    if not folder.is_dir():
        return out
    for path in sorted(folder.glob("*.pt")):
        meta = manifest(path)
        out[(str(meta["plan"]["task"]), str(meta["plan"]["gripper"]))] = path
    return out


def manifest(path: Path) -> dict[str, Any]:
    """The manifest of a checkpoint (``<path>.json``)."""
    side = Path(path).with_suffix(".json")
    if not side.is_file():
        raise PolicyError(f"checkpoint {path} has no manifest {side.name}")
    return dict(json.loads(side.read_text()))


def checkpoint_for(task: str, gripper: str, folder: Path | None = None) -> Path:
    """The registered checkpoint of a cell; the error names the cells that have one."""
    cells = registered(folder)
    if (task, gripper) not in cells:
        have = ", ".join(f"{t} x {g}" for t, g in sorted(cells)) or "none"
        raise PolicyError(f"no learned checkpoint registered for {task} x {gripper} (cells with one: {have}); "
                          f"train one (python -m forgeplus_train.train_all) or ask for --policy expert by name")
    return cells[(task, gripper)]


def regression_inputs(policy: MlpPolicy, n: int = 4) -> np.ndarray:
    """Fixed observations in the network's own input range: (n, its observation dims)."""
    rng = np.random.default_rng(12345)
    x: np.ndarray = rng.normal(size=(n, policy.obs_dim)) * policy.obs_std + policy.obs_mean
    return x


def register(path: Path, folder: Path | None = None) -> Path:
    """Copy a trained checkpoint and its manifest into the registry (``folder``, default the
    package's), adding the sha256 and the regression outputs; returns the registered path."""
    path = Path(path)
    policy = load_checkpoint(path)
    meta = manifest(path)
    task, gripper = str(meta["plan"]["task"]), str(meta["plan"]["gripper"])
    folder = checkpoint_dir() if folder is None else Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / f"{task}_{gripper}.pt"
    shutil.copyfile(path, target)
    meta["sha256"] = hashlib.sha256(target.read_bytes()).hexdigest()
    x = regression_inputs(policy)
    meta["regression"] = {"inputs": "forgeplus_control.checkpoints.regression_inputs",
                          "outputs": [policy(v).tolist() for v in x]}
    if policy.release_head is not None:
        meta["regression"]["release_logits"] = [policy.release_head.logit(v) for v in x]
    target.with_suffix(".json").write_text(json.dumps(meta, indent=1))
    return target


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m forgeplus_control.checkpoints", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    sub.add_parser("list")
    r = sub.add_parser("register")
    r.add_argument("path", type=Path)
    args = p.parse_args(argv)
    try:
        if args.cmd == "register":
            print(f"registered {register(args.path)}")
            return 0
        for (task, gripper), path in registered().items():
            meta = manifest(path)
            plan = meta["plan"]
            print(f"{task} x {gripper}: {path.name} sha256 {meta['sha256'][:12]}, F_cmd {plan['f_cmd_range_n']} N, "
                  f"classes {plan['object_classes']}, flows {plan['flows']}, {len(meta['rounds'])} rounds, "
                  f"{meta['rounds'][-1]['samples']} samples")
        return 0
    except PolicyError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
