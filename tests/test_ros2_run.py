"""``ros2 run <package> <executable>`` finds what the README's setup installed: the package's
prefix from the ament index (``ament_index_python``, as ros2cli resolves it), then
``<prefix>/lib/<package>/<executable>``. ros2cli itself is not on PyPI; this is its lookup."""
from __future__ import annotations

import ast
import os
import subprocess
from pathlib import Path

import pytest
from ament_index_python.packages import get_package_prefix

from forgeplus_bringup import confined_env, domain_id_for_run
from test_package_order import ROOT, SOURCES

INSTALL = ROOT / "install"


def _ament_env() -> dict[str, str]:
    venv = Path(os.environ.get("VIRTUAL_ENV", ROOT / ".venv"))
    return {**os.environ, "AMENT_PREFIX_PATH": f"{INSTALL}:{venv}"}


def console_scripts(setup_py: Path) -> list[str]:
    """The executable names a package's setup.py declares (its console_scripts)."""
    for node in ast.walk(ast.parse(setup_py.read_text())):
        if isinstance(node, ast.keyword) and node.arg == "entry_points":
            scripts = ast.literal_eval(node.value)["console_scripts"]
            return [entry.split("=")[0].strip() for entry in scripts]
    return []


@pytest.mark.parametrize("package", sorted(SOURCES))
def test_every_executable_is_where_ros2_run_looks(package: str, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setenv("AMENT_PREFIX_PATH", _ament_env()["AMENT_PREFIX_PATH"])
    names = console_scripts(SOURCES[package].parent / "setup.py")
    assert names, f"{package} declares no executable"
    for name in names:
        path = Path(get_package_prefix(package)) / "lib" / package / name
        assert path.is_file() and os.access(path, os.X_OK), f"ros2 run {package} {name}: no {path}"


def test_the_sweep_and_a_node_start_from_there(monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setenv("AMENT_PREFIX_PATH", _ament_env()["AMENT_PREFIX_PATH"])
    sweep = Path(get_package_prefix("forgeplus_eval")) / "lib" / "forgeplus_eval" / "sweep"
    out = subprocess.run([str(sweep), "--help"], capture_output=True, text=True, timeout=120, env=_ament_env())
    assert out.returncode == 0 and "usage:" in out.stdout and "--budget" in out.stdout, out.stderr
    # a node started as ros2 run would: it refuses a bad parameter by name, and exits 2
    node = Path(get_package_prefix("forgeplus_sim")) / "lib" / "forgeplus_sim" / "sim_node"
    env = confined_env(domain_id_for_run(os.getpid() + 67), base=_ament_env())  # DDS on this machine only
    out = subprocess.run([str(node), "--ros-args", "-p", "clock:=sundial"], capture_output=True, text=True,
                         timeout=120, env=env)
    assert out.returncode == 2 and "parameter clock: Input should be 'lockstep' or 'realtime' (got 'sundial')" in (
        out.stdout + out.stderr)


def test_every_node_refuses_a_bad_parameter_by_name(monkeypatch: pytest.MonkeyPatch):
    """Each node's parameters are a typed model: a refused one is named with its value, exit 2."""
    monkeypatch.setenv("AMENT_PREFIX_PATH", _ament_env()["AMENT_PREFIX_PATH"])
    env = confined_env(domain_id_for_run(os.getpid() + 71), base=_ament_env())
    cases = [("forgeplus_control", "control_node", "k_max:=-2", "parameter k_max: Input should be greater than or equal to 0"),
             ("forgeplus_llm", "supervisor_node", "backend:=oracle", "parameter backend: Input should be 'reasoned'"),
             ("forgeplus_eval", "evaluator_node", "out_dir:=''", "parameter out_dir: String should have at least 1 character")]
    for package, executable, parameter, message in cases:
        node = Path(get_package_prefix(package)) / "lib" / package / executable
        out = subprocess.run([str(node), "--ros-args", "-p", parameter], capture_output=True, text=True, timeout=120,
                             env=env)
        assert out.returncode == 2 and message in out.stdout + out.stderr, (executable, out.stdout + out.stderr)
