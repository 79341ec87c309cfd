"""A full disk is named as such, on a real small filesystem (a tmpfs mounted for the test):

- a result file is replaced whole or kept as it was, a journal line appended whole or not at
  all, and no ``*.tmp`` is left (``forgeplus_eval.files``, ``SweepResults``);
- the recorder drops the bag in flight (its folder removed, its space free) and names it;
- a node whose write fails for permission exits 77 with one line, no traceback;
- a sweep into a nearly full filesystem stops at once with one clear line (exit code 3), no
  traceback, no restart of its graph, every finished episode journaled with its bag; once
  space is freed, ``--resume`` completes it with the episodes of a run that had space.

Mounting needs root (CAP_SYS_ADMIN): the tests skip, saying so, where it is not permitted.
"""
from __future__ import annotations

import errno
import json
import os
import pickle
import subprocess
import sys
import textwrap
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from forgeplus_eval.errors import StorageError
from forgeplus_eval.files import append_line, write_atomic
from forgeplus_sim.transport.exit_codes import (NO_SPACE_EXIT_CODE, NOT_PERMITTED_EXIT_CODE, find_storage_error,
                                                parse_storage_line, storage_line)

ROOT = Path(__file__).resolve().parents[1]
Mount = Callable[[str], Path]


@pytest.fixture
def tmpfs(tmp_path: Path) -> Iterator[Mount]:
    """``mount(size)``: a new tmpfs of ``size`` (``900k``, ``4m``) under ``tmp_path``, unmounted after."""
    mounted: list[Path] = []

    def mount(size: str) -> Path:
        where = tmp_path / f"fs{len(mounted)}"
        where.mkdir()
        done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)],
                              capture_output=True, text=True)
        if done.returncode != 0:
            pytest.skip(f"mounting a tmpfs is not permitted here (needs root with CAP_SYS_ADMIN): "
                        f"{done.stderr.strip()}")
        mounted.append(where)
        return where

    yield mount
    for where in reversed(mounted):
        if subprocess.run(["umount", str(where)], capture_output=True).returncode != 0:
            subprocess.run(["umount", "-l", str(where)], check=True)  # a process still holds a file there


def _fill(folder: Path) -> None:
    """Take every free block of ``folder``'s filesystem."""
    fd = os.open(folder / "filler", os.O_WRONLY | os.O_CREAT)
    try:
        while True:
            os.write(fd, bytes(65536))  # short once little is left, then ENOSPC
    except OSError as err:
        assert err.errno == errno.ENOSPC
    finally:
        os.close(fd)


def test_a_result_file_is_replaced_whole_or_kept_and_no_tmp_is_left(tmpfs: Mount):
    fs = tmpfs("256k")
    write_atomic(fs / "sweep.json", "old")
    _fill(fs)
    with pytest.raises(OSError) as failed:
        write_atomic(fs / "sweep.json", "x" * 200_000)
    assert failed.value.errno == errno.ENOSPC
    assert (fs / "sweep.json").read_text() == "old"
    assert sorted(p.name for p in fs.iterdir()) == ["filler", "sweep.json"]  # no sweep.json.tmp


def test_a_journal_line_is_appended_whole_or_not_at_all(tmpfs: Mount):
    fs = tmpfs("256k")
    append_line(fs / "journal.jsonl", '{"seed": 1}\n')
    _fill(fs)
    with pytest.raises(OSError, match="No space left on device"):
        append_line(fs / "journal.jsonl", json.dumps({"seed": 2, "log": "x" * 20_000}) + "\n")
    assert (fs / "journal.jsonl").read_text() == '{"seed": 1}\n'  # cut back: the next line starts on its own


def test_the_results_raise_a_storage_error_and_keep_what_they_held(tmpfs: Mount):
    from forgeplus_eval.cells import Cell
    from forgeplus_eval.sweep_results import SweepResults

    fs = tmpfs("256k")
    cell = Cell("supervisor", "none", "franka_hand", "abs_gear", "none")
    results = SweepResults(fs / "out", {"seed": 0, "note": "x" * 100_000}, [cell], lambda name, records: {},
                           lambda out, rows: None)
    results.open(resume=False)
    (fs / "out" / "sweep.json").write_text("{}")
    _fill(fs)
    with pytest.raises(StorageError, match=r"no space left on device \(errno 28\) writing .*sweep.json") as failed:
        results.write()
    assert failed.value.no_space and failed.value.errno == errno.ENOSPC
    assert (fs / "out" / "sweep.json").read_text() == "{}" and not list(fs.rglob("*.tmp"))


def test_the_recorder_drops_the_bag_in_flight_and_names_it(tmpfs: Mount):
    from forgeplus_eval.recording import EpisodeRecorder

    fs = tmpfs("512k")
    rec = EpisodeRecorder(fs / "run")
    rec.begin("ep_0001_seed3")
    with pytest.raises(OSError) as failed:
        for k in range(10_000):  # far more than the filesystem holds
            rec.write_private(k, {"k": k, "pad": "x" * 1000})
        rec.end({"seed": 3})
    assert failed.value.errno == errno.ENOSPC and failed.value.filename == str(fs / "run" / "ep_0001_seed3")
    assert not rec.recording and not (fs / "run" / "ep_0001_seed3").exists()  # its space is free again
    rec.begin("ep_0002_seed4")  # the next episode records as usual
    rec.write_private(0, {"k": 0})
    rec.end({"seed": 4})
    assert (fs / "run" / "ep_0002_seed4" / "metadata.yaml").exists()
    assert [json.loads(x)["seed"] for x in (fs / "run" / "episodes.jsonl").read_text().splitlines()] == [4]


def test_a_storage_error_is_found_told_and_carried_whole():
    full = OSError(errno.ENOSPC, "No space left on device", "/out/shards/graph0/ep_0002_seed7201")
    try:
        try:
            raise full
        except OSError as err:
            raise RuntimeError("the clean-up failed too") from err
    except RuntimeError as wrapped:
        assert find_storage_error(wrapped) is full
    assert find_storage_error(OSError(errno.ENOENT, "No such file or directory", "/x")) is None
    line = storage_line(full)
    assert line == "storage error (errno 28, No space left on device): /out/shards/graph0/ep_0002_seed7201"
    assert parse_storage_line(f"[INFO] up\n{line}\n") == (28, "/out/shards/graph0/ep_0002_seed7201")
    err = StorageError(errno.ENOSPC, "/out/x", "node fast exited with 74", {"records": []})
    again = pickle.loads(pickle.dumps(err))  # through a pipe or Ray whole
    assert (again.errno, again.path, again.detail, again.result, str(again)) == (
        err.errno, err.path, err.detail, err.result, str(err))
    assert err.stop_line(Path("/out"), "sweep --out /out --resume") == (
        "sweep: no space left on device writing /out (errno 28); free space, then: sweep --out /out --resume")
    denied = StorageError(errno.EACCES, "/elsewhere/tmp/f")
    assert denied.stop_line(Path("/out"), "c") == "sweep: permission denied writing /elsewhere/tmp (errno 13); " \
                                                  "make it writable, then: c"


def test_a_node_died_of_storage_says_so_and_its_line_is_read(tmp_path: Path):
    from forgeplus_bringup.errors import NodeDied

    (tmp_path / "fast.log").write_text("[INFO] up\nstorage error (errno 28, No space left on device): /o/ep\n")
    died = NodeDied({"fast": NO_SPACE_EXIT_CODE, "encoder": -15}, str(tmp_path), "during episode seed 3")
    assert died.storage == {"fast": NO_SPACE_EXIT_CODE}
    assert "fast (exit code 74: a write failed for space)" in str(died) and "encoder (exit code -15)" in str(died)
    err = StorageError.from_exit_codes(died.storage, died.log_dir)
    assert (err.errno, err.path) == (errno.ENOSPC, "/o/ep") and "node fast exited with 74" in err.detail
    silent = StorageError.from_exit_codes({"worker": NOT_PERMITTED_EXIT_CODE}, tmp_path / "missing")
    assert (silent.errno, silent.path) == (errno.EACCES, "")  # its line could not be written: the code says


def test_a_pool_worker_hands_on_a_storage_error_with_what_its_shard_finished(tmp_path: Path,
                                                                           monkeypatch: pytest.MonkeyPatch):
    import io
    import queue

    from forgeplus_eval import runners
    from forgeplus_eval.shards import Shard, SweepSpec

    spec = SweepSpec(task="gear", flow="pinned", policy="learned", backend="reasoned", step_cap_s=6.0, seed=0)
    shard = Shard(cell=("class_table", "none", "franka_hand", "abs_gear", "none"), seeds=(0, 1))
    finished = {"shard": shard.model_dump(mode="json"), "records": [{"seed": 0}], "lost": [], "wall_s": 1.0}

    def full(*_: object) -> dict[str, Any]:
        raise StorageError(errno.ENOSPC, "/out/shards/w/graph0/ep_0002_seed1", "node fast exited with 74", finished)

    monkeypatch.setattr(runners, "run_shard", full)
    work = tmp_path / "try0"
    work.mkdir()
    (work / "task.json").write_text(json.dumps({"spec": spec.model_dump(mode="json"),
                                                "shard": shard.model_dump(mode="json")}))
    said: list[dict[str, Any]] = []
    assert runners.serve(tmp_path / "worker", io.StringIO(f"{work}\n"), said.append) == NO_SPACE_EXIT_CODE
    assert not (work / "result.json").exists()  # the result comes with the message: the disk is full
    (message,) = said

    class Worker:  # what the pool's driver knows of the worker that said it
        task = (shard, 0, work)

    class Handlers:
        merged: list[dict[str, Any]] = []

        def done(self, shard: Shard, result: dict[str, Any], work_dir: Path) -> None:
            self.merged.append(result)

        def failed(self, shard: Shard, error: str) -> None:
            raise AssertionError(f"a storage error is no failed shard: {error}")

        def event(self, event: dict[str, Any]) -> None:
            pass

    on = Handlers()
    inbox: queue.Queue[tuple[Any, dict[str, Any]]] = queue.Queue()
    inbox.put((Worker(), json.loads(json.dumps(message))))
    with pytest.raises(StorageError, match=r"no space left on device \(errno 28\) writing .*ep_0002_seed1") as stopped:
        runners.PoolRunner._take(inbox, on)
    assert on.merged == [finished] and stopped.value.result == finished  # what it finished is merged, not retried


def test_a_node_whose_write_is_not_permitted_exits_77_with_one_line(tmpfs: Mount):
    pytest.importorskip("rclpy")
    fs = tmpfs("64k")
    subprocess.run(["mount", "-o", "remount,ro", str(fs)], check=True)
    node = textwrap.dedent(f"""
        import sys
        from forgeplus_eval.recording import EpisodeRecorder
        from forgeplus_sim.transport.node_main import run_node

        def build():
            EpisodeRecorder({str(fs / "run")!r})  # before any node: no DDS participant
            raise AssertionError("unreachable")

        sys.exit(run_node(build, []))
    """)
    done = subprocess.run([sys.executable, "-c", node], capture_output=True, text=True, timeout=120)
    assert done.returncode == NOT_PERMITTED_EXIT_CODE, done.stderr
    assert done.stderr.strip() == f"storage error (errno 30, Read-only file system): {fs / 'run'}"


# ---- a sweep into a nearly full filesystem ---------------------------------------------
# one cell of clean episodes with the class budget (no budget setter to ask): ~5 s each here
SWEEP = ["--budget", "class_table", "--recovery", "none", "--disturbance", "none", "--episodes", "2",
         "--seed", "7200", "--step-cap-s", "6", "--workers", "1", "--shard-size", "1"]
CELL = "class_table-none-franka_hand-abs_gear-none"


def _sweep(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "forgeplus_eval.sweep", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)


def _allocated(folder: Path) -> int:
    """What the files under ``folder`` take on disk [bytes] (whole blocks)."""
    return sum(p.stat().st_blocks * 512 for p in folder.rglob("*") if p.is_file())


def _episodes(out: Path) -> list[dict[str, Any]]:
    """What must not depend on where the sweep stopped: each episode's seed and outcome."""
    keys = ("seed", "success", "attempts", "decisions", "f_max_n")
    return [{**{k: e[k] for k in keys}, "peak_contact_n": e["verdict"]["peak_contact_n"],
             "broken": e["verdict"]["broken"]} for e in json.loads((out / "sweep.json").read_text())["episodes"]]


@pytest.mark.xdist_group("ros_graph")
def test_a_sweep_into_a_full_disk_stops_with_one_line_and_resume_completes_it(tmp_path: Path, tmpfs: Mount):
    pytest.importorskip("rclpy")
    reference = tmp_path / "reference"
    done = _sweep(*SWEEP, "--out", str(reference))
    assert done.returncode == 0, done.stderr
    # room for everything the run with space wrote but half of its second episode's bag: the first
    # episode is committed, the second cannot be
    second = _allocated(reference / CELL / "ep_0002_seed7201")
    fs = tmpfs(f"{(_allocated(reference) - second // 2) // 1024}k")
    out = fs / "out"

    full = _sweep(*SWEEP, "--out", str(out))
    assert full.returncode == 3, full.stderr
    assert "Traceback" not in full.stderr and "LOST" not in full.stderr and "died" not in full.stderr
    python = os.path.relpath(sys.executable, ROOT)  # as the sweep names it, run from ROOT
    python = sys.executable if python.startswith("..") else python
    command = f"{python} -m forgeplus_eval.sweep {' '.join(SWEEP)} --out {out} --resume"
    assert full.stderr.splitlines()[-1] == (f"sweep: no space left on device writing {out} (errno 28); "
                                            f"free space, then: {command}")
    assert not list(fs.rglob("*.tmp"))
    journal = [json.loads(x) for x in (out / "journal.jsonl").read_text().splitlines()]
    assert [r["seed"] for r in journal] == [7200]  # the finished episode, with its bag
    assert (out / CELL / "ep_0001_seed7200" / "metadata.yaml").exists()
    assert not (out / CELL / "ep_0002_seed7201").exists()
    body = json.loads((out / "sweep.json").read_text())
    assert body["lost_to_infrastructure"] == [] and body["failed_shards"] == [] and body["retried_shards"] == {}
    assert [p.name for p in (out / "shards").glob("serial.*/graph*")] == ["graph0"]  # no restart
    assert not list(out.glob("shards/serial.*/graph0/ep_*"))  # the bag in flight is gone
    (fast_log,) = out.glob("shards/serial.*/graph0/logs/fast.log")
    assert parse_storage_line(fast_log.read_text()) is not None  # the node said which write failed

    subprocess.run(["mount", "-o", "remount,size=8m", str(fs)], check=True)  # space freed
    resumed = _sweep(*SWEEP, "--out", str(out), "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert "1 episode(s) resumed" in resumed.stderr
    assert _episodes(out) == _episodes(reference)
    assert [json.loads(x)["seed"] for x in (out / "journal.jsonl").read_text().splitlines()] == [7200, 7201]
    assert all((out / CELL / f"ep_000{i}_seed720{i - 1}" / "metadata.yaml").exists() for i in (1, 2))
    assert not list(fs.rglob("*.tmp"))
