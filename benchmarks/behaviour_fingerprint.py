"""The behaviour of a code version, as files to compare before and after a change that must
not change it (issue 14's restructure: "same seeds give the same episodes, bit for bit").

    .venv/bin/python benchmarks/behaviour_fingerprint.py --out /tmp/before
    ... change the code ...
    .venv/bin/python benchmarks/behaviour_fingerprint.py --out /tmp/after
    diff -r /tmp/before /tmp/after   # nothing: the same episodes

It runs, per gripper, in-process gate episodes (the learned gear on ABS, a slip episode with
the reasoned supervisor's recovery, the learned bottle on glass; the scripted expert on the
gear, a slip and a rim wedge) and one split-graph sweep
episode (five node processes, a slip with the supervisor), and writes each episode's record
without what depends on the wall clock or the file system (times, paths, code version), and
a sha256 of each bag's contact, command, joint and pose messages, per topic.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
from pathlib import Path

GRIPPERS = ("franka_hand", "robotiq_2f140")
VOLATILE = {"run_id", "graph_id", "wall_s", "ticks_per_s", "bag", "code_version", "started", "elapsed_s", "out", "json", "time_s",
            "created", "host", "latency_s"}
BAG_TOPICS = ("/forgeplus/contact", "/forgeplus/command", "/forgeplus/joint_states", "/forgeplus/part_pose")
# the in-process runner's module (it moved from forgeplus_control to forgeplus_eval)
GATE_MODULE = ["forgeplus_eval.gate"]  # --gate: before the restructure it was forgeplus_control.gate


def stable(value: object) -> object:
    """``value`` without its volatile keys, at any depth."""
    if isinstance(value, dict):
        return {k: stable(v) for k, v in sorted(value.items()) if k not in VOLATILE}
    if isinstance(value, list):
        return [stable(v) for v in value]
    return value


def gate(out: Path, name: str, *args: str) -> None:
    raw = out / f"{name}.raw.json"
    subprocess.run([sys.executable, "-m", GATE_MODULE[0], *args, "--json", str(raw)], check=True, capture_output=True)
    report = json.loads(raw.read_text())
    raw.unlink()
    (out / f"{name}.json").write_text(json.dumps(stable(report["episodes"]), indent=1, sort_keys=True))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--gate", default=GATE_MODULE[0], help="the in-process runner's module (forgeplus_control.gate "
                                                           "before the restructure)")
    args = p.parse_args()
    GATE_MODULE[0] = args.gate
    args.out.mkdir(parents=True, exist_ok=True)
    for g in GRIPPERS:
        gate(args.out, f"gate-gear-abs-{g}", "--task", "gear", "--gripper", g, "--episodes", "2", "--seed", "7200")
        gate(args.out, f"gate-gear-slip-{g}", "--task", "gear", "--gripper", g, "--episodes", "1", "--seed", "0",
             "--disturbance", "slip_tilt", "--recovery", "reasoned", "--step-cap-s", "30")
        gate(args.out, f"gate-bottle-glass-{g}", "--task", "bottle", "--gripper", g, "--episodes", "1",
             "--seed", "7200")
        # the training-only scripted expert (by name), clean and with the slow layer's recovery
        gate(args.out, f"gate-expert-gear-{g}", "--policy", "expert", "--task", "gear", "--gripper", g, "--episodes", "2",
             "--seed", "7200")
        gate(args.out, f"gate-expert-slip-{g}", "--policy", "expert", "--task", "gear", "--gripper", g, "--episodes", "1",
             "--seed", "0", "--disturbance", "slip_tilt", "--recovery", "reasoned", "--step-cap-s", "30")
        gate(args.out, f"gate-expert-wedge-{g}", "--policy", "expert", "--task", "bottle", "--gripper", g, "--episodes",
             "1", "--seed", "7200", "--disturbance", "aim_error", "--recovery", "reasoned")
        print(f"gates of {g} written", flush=True)
    sweep = args.out / "sweep-run"
    subprocess.run([sys.executable, "-m", "forgeplus_eval.sweep", "--gripper", *GRIPPERS, "--disturbance",
                    "slip_tilt", "--recovery", "supervisor", "--episodes", "1", "--graph", "split", "--workers", "1",
                    "--out", str(sweep)],
                   check=True, capture_output=True)
    lines = sorted(json.dumps(stable(json.loads(x)), sort_keys=True)
                   for f in sorted(sweep.glob("*/episodes.jsonl")) for x in f.read_text().splitlines())  # not shards/
    (args.out / "sweep-episodes.jsonl").write_text("\n".join(lines) + "\n")
    digests = {}
    from rosbags.rosbag2 import Reader

    for bag in sorted(p.parent for p in sweep.rglob("*.mcap")):
        # every tick's bytes, topic by topic (the topics' interleaving is the receiver's)
        per_topic = {topic: hashlib.sha256() for topic in BAG_TOPICS}
        with Reader(bag) as reader:
            for connection, _, raw in reader.messages():
                if connection.topic in per_topic:
                    per_topic[connection.topic].update(bytes(raw))
        digests[str(bag.relative_to(sweep))] = {topic: h.hexdigest() for topic, h in per_topic.items()}
    (args.out / "sweep-bags.json").write_text(json.dumps(digests, indent=1, sort_keys=True))
    table = json.loads((sweep / "sweep.json").read_text())
    (args.out / "sweep-table.json").write_text(json.dumps(stable(table), indent=1, sort_keys=True))
    print(f"split-graph sweep written ({len(lines)} episodes)", flush=True)


if __name__ == "__main__":
    main()
