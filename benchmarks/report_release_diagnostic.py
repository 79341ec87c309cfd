"""Report (not a test): is the release signal linearly separable on the raw observation?

The paper checks it with a logistic regression before it trains its input-skip release head.
This collects the expert's labelled states of one training round (``train_bc``'s labels:
the release on the first 5 ticks of the expert's release, which starts 12 ticks after the
geometric seat; nothing after the gripper opened), fits a logistic regression (ridge 1e-3,
Newton's method) on the raw observation (dims 0-33 of the learned skill's features, the last
being F_cmd), standardized, on the episodes of even index, and scores it on the odd ones:
accuracy, precision and recall at 0.5, ROC AUC, and the margin (lowest positive logit minus
highest negative logit; above 0: separable by this fit).

    .venv/bin/python benchmarks/report_release_diagnostic.py --task gear --gripper franka_hand --episodes 24
"""
from __future__ import annotations

import argparse
import json

import numpy as np

from forgeplus_control.features import LEGACY_OBS_DIM
from forgeplus_train.release_head import fit_logistic
from forgeplus_train.plan import TrainingPlan
from forgeplus_train.train_bc import Dataset, collect
from forgeplus_sim import GRIPPERS, TASKS, classes_for_task


def auc(score: np.ndarray, y: np.ndarray) -> float:
    """ROC AUC by ranks (the probability that a positive outranks a negative)."""
    ranks = np.argsort(np.argsort(score)) + 1.0
    n_pos, n_neg = y.sum(), len(y) - y.sum()
    return float((ranks[y == 1].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="gear", choices=TASKS)
    p.add_argument("--gripper", default="franka_hand", choices=GRIPPERS)
    p.add_argument("--episodes", type=int, default=24)
    p.add_argument("--seed", type=int, default=400_000)
    p.add_argument("--json", default=None)
    args = p.parse_args()
    plan = TrainingPlan(task=args.task, gripper=args.gripper, object_classes=classes_for_task(args.task),
                        slip_share=0.0, episodes=args.episodes, seed=args.seed)
    data, episode_of = Dataset(), []
    for k, record in enumerate(collect(plan, 0, data)):
        episode_of += [k] * record["samples"]
    x, y = data.arrays()
    raw, label = x[:, :LEGACY_OBS_DIM], y[:, 7]
    ep = np.array(episode_of)
    train, test = ep % 2 == 0, ep % 2 == 1
    mean, std = raw[train].mean(0), np.maximum(raw[train].std(0), 1e-9)
    z = (raw - mean) / std
    w = fit_logistic(z[train], label[train])
    logit = np.c_[z, np.ones(len(z))] @ w
    out = {"task": args.task, "gripper": args.gripper, "episodes": args.episodes, "samples": len(y),
           "positives": int(label.sum())}
    for name, m in (("train", train), ("held_out", test)):
        s, t = logit[m], label[m]
        pred = s > 0
        tp, fp, fn = int((pred & (t == 1)).sum()), int((pred & (t == 0)).sum()), int((~pred & (t == 1)).sum())
        out[name] = {"samples": int(m.sum()), "positives": int(t.sum()), "accuracy": float((pred == (t == 1)).mean()),
                     "precision": tp / max(tp + fp, 1), "recall": tp / max(tp + fn, 1), "auc": auc(s, t),
                     "margin": float(s[t == 1].min() - s[t == 0].max()), "false_positives": fp}
    top = np.argsort(-np.abs(w[:-1]))[:5]
    out["largest_weights"] = {int(i): round(float(w[i]), 2) for i in top}
    print(json.dumps(out, indent=1))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
