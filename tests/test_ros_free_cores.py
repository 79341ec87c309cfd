"""Every package's core imports with rclpy and every message package made unimportable
(docs/ARCHITECTURE.md: ROS-free cores, thin nodes); only the nodes, the ROS transport, the composed
process, the process orchestration and the sweep over graphs need them."""
from __future__ import annotations

import json
import subprocess
import sys

from test_package_order import modules

# the modules that are ROS by nature (docs/ARCHITECTURE.md)
ROS_SIDE = ("forgeplus_sim.transport", "forgeplus_bringup", "forgeplus_eval.composed", "forgeplus_eval.sweep")
BLOCKED = ("rclpy", "forgeplus_interfaces", "std_msgs", "geometry_msgs", "sensor_msgs", "rosgraph_msgs",
           "builtin_interfaces", "rosidl_runtime_py")  # rosbags is a plain bag library: the recorder uses it

PROBE = """
import importlib, importlib.abc, json, sys

class Blocked(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ImportError(f"{name} is blocked: a core must not need it")
        return None

sys.meta_path.insert(0, Blocked())
failed = {}
for name in CORES:
    try:
        importlib.import_module(name)
    except Exception as err:
        failed[name] = f"{type(err).__name__}: {err}"
print(json.dumps(failed))
"""


def cores() -> list[str]:
    return sorted(m for m in modules() if not m.endswith("_node") and not m.startswith(ROS_SIDE)
                  and not m.endswith("__main__"))


def probe(names: list[str], blocked: tuple[str, ...] = BLOCKED) -> dict[str, str]:
    code = f"BLOCKED = {blocked!r}\nCORES = {names!r}\n" + PROBE
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=300)
    return json.loads(out.stdout.splitlines()[-1])


def test_every_core_imports_without_ros():
    names = cores()
    assert "forgeplus_sim.world" in names and "forgeplus_eval.replay" in names and "forgeplus_train.train_bc" in names
    assert probe(names) == {}


def test_the_probe_catches_a_module_that_needs_ros():
    failed = probe(["forgeplus_sim.sim_node"])
    assert "blocked" in failed["forgeplus_sim.sim_node"]
