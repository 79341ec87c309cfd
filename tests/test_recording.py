"""Episode recordings: rosbag2 layout with MCAP storage, readable by rosbags and by the
mcap reader with mcap-ros2-support; a crash keeps every finished episode."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from rosbags.rosbag2 import Reader

from forgeplus_eval.recording import PRIVATE_TOPIC, EpisodeRecorder, find_interface_msgs

pytestmark = pytest.mark.skipif(find_interface_msgs() is None, reason="forgeplus_interfaces not built (./dev setup)")


def record_episode(rec: EpisodeRecorder, name: str, ticks: int, f_break: float) -> None:
    ts = rec.typestore
    Wrench, Header, Time = (ts.types[t] for t in ("geometry_msgs/msg/WrenchStamped", "std_msgs/msg/Header",
                                                   "builtin_interfaces/msg/Time"))
    Vector3, WrenchT = ts.types["geometry_msgs/msg/Vector3"], ts.types["geometry_msgs/msg/Wrench"]
    Contact = ts.types["forgeplus_interfaces/msg/ContactReport"]
    rec.begin(name)
    for k in range(ticks):
        t_ns = k * 8_333_333
        header = Header(stamp=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9), frame_id="ft")
        wrench = Wrench(header=header, wrench=WrenchT(force=Vector3(x=0.0, y=0.0, z=-float(k)),
                                                      torque=Vector3(x=0.0, y=0.0, z=0.0)))
        rec.write_message("/forgeplus/wrench", "geometry_msgs/msg/WrenchStamped", t_ns, wrench)
        contact = Contact(header=header, tick=k, peak_env_normal_n=float(k), mean_env_normal_n=0.0,
                          peak_single_env_normal_n=0.0, final_env_normal_n=0.0, grip_normal_n=20.0,
                          pads_touching=2, touching=["shaft"], tool_env_normal_n=0.0)
        rec.write_message("/forgeplus/contact", "forgeplus_interfaces/msg/ContactReport", t_ns, contact)
    rec.write_private(ticks * 8_333_333, {"f_break_n": f_break, "broken": False})
    rec.end({"seed": 1})


def test_bags_read_back_with_rosbags_and_mcap(tmp_path: Path):
    rec = EpisodeRecorder(tmp_path / "run")
    record_episode(rec, "ep_0000", 5, 37.5)
    record_episode(rec, "ep_0001", 3, 41.0)
    bag = tmp_path / "run" / "ep_0000"
    assert (bag / "metadata.yaml").is_file()
    with Reader(bag) as reader:
        topics = {c.topic: c for c in reader.connections}
        assert set(topics) == {"/forgeplus/wrench", "/forgeplus/contact", PRIVATE_TOPIC}
        assert topics["/forgeplus/contact"].msgtype == "forgeplus_interfaces/msg/ContactReport"
        peaks = [rec.typestore.deserialize_cdr(raw, c.msgtype).peak_env_normal_n
                 for c, _, raw in reader.messages() if c.topic == "/forgeplus/contact"]
        assert peaks == [0.0, 1.0, 2.0, 3.0, 4.0]
        private = [json.loads(rec.typestore.deserialize_cdr(raw, c.msgtype).data)
                   for c, _, raw in reader.messages() if c.topic == PRIVATE_TOPIC]
        assert private == [{"broken": False, "f_break_n": 37.5}]

    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    (mcap_file,) = bag.glob("*.mcap")
    with open(mcap_file, "rb") as f:
        decoded = [(ch.topic, msg) for _, ch, _, msg in make_reader(f, decoder_factories=[DecoderFactory()])
                   .iter_decoded_messages()]
    forces = [m.wrench.force.z for topic, m in decoded if topic == "/forgeplus/wrench"]
    assert forces == [0.0, -1.0, -2.0, -3.0, -4.0]
    assert [m.touching for t, m in decoded if t == "/forgeplus/contact"][0] == ["shaft"]
    index = [json.loads(line) for line in (tmp_path / "run" / "episodes.jsonl").read_text().splitlines()]
    assert [i["episode"] for i in index] == ["ep_0000", "ep_0001"]
    assert index[1]["messages"]["/forgeplus/wrench"] == 3


def test_a_crash_keeps_the_finished_episodes(tmp_path: Path):
    script = f"""
import os, sys
sys.path.insert(0, {str(Path(__file__).parent)!r})
from test_recording import record_episode
from forgeplus_eval.recording import EpisodeRecorder
rec = EpisodeRecorder({str(tmp_path / "run")!r})
record_episode(rec, "ep_0000", 4, 30.0)
rec.begin("ep_0001")
rec.write_private(0, {{"f_break_n": 33.0}})
os._exit(3)  # killed mid-episode
"""
    assert subprocess.run([sys.executable, "-c", script], timeout=120).returncode == 3
    with Reader(tmp_path / "run" / "ep_0000") as reader:
        assert reader.message_count == 9
    index = (tmp_path / "run" / "episodes.jsonl").read_text().splitlines()
    assert [json.loads(line)["episode"] for line in index] == ["ep_0000"]
    assert not (tmp_path / "run" / "ep_0001" / "metadata.yaml").exists()  # the one in flight is lost


def test_a_stop_that_lands_as_the_bag_is_indexed_leaves_no_episode_open(tmp_path: Path,
                                                                        monkeypatch: pytest.MonkeyPatch):
    """SIGINT's KeyboardInterrupt may land anywhere in a node's callback: once the episode's
    index line is written, the recorder must no longer be recording it (the evaluator's on-exit
    finish would end it a second time, writing into a closed bag)."""
    from forgeplus_eval import recording

    written = recording.append_line

    def then_interrupted(path: Path, line: str) -> None:
        written(path, line)
        raise KeyboardInterrupt

    rec = EpisodeRecorder(tmp_path / "run")
    monkeypatch.setattr(recording, "append_line", then_interrupted)
    with pytest.raises(KeyboardInterrupt):
        record_episode(rec, "ep_0000", 4, 30.0)
    assert not rec.recording
    with Reader(tmp_path / "run" / "ep_0000") as reader:
        assert reader.message_count == 9


def test_recorder_errors_name_the_problem(tmp_path: Path):
    rec = EpisodeRecorder(tmp_path / "run")
    with pytest.raises(Exception, match="call begin"):
        rec.write_private(0, {})
    rec.begin("ep_0000")
    with pytest.raises(Exception, match="unknown message type"):
        rec.write_cdr("/x", "nope_msgs/msg/Nope", 0, b"")
    with pytest.raises(Exception, match="still being recorded"):
        rec.begin("ep_0001")


def test_replay_flags_a_bag_whose_record_disagrees(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    from forgeplus_eval import replay

    rec = EpisodeRecorder(tmp_path / "run")
    ts = rec.typestore
    Event = ts.types["forgeplus_interfaces/msg/EpisodeEvent"]
    rec.begin("ep_0001_seed4")
    rec.write_message("/forgeplus/episode_events", "forgeplus_interfaces/msg/EpisodeEvent", 0,
                      Event(header=ts.types["std_msgs/msg/Header"](stamp=ts.types["builtin_interfaces/msg/Time"](
                          sec=0, nanosec=0), frame_id=""), episode=1, seed=4, run_id="r4", event="started", tick=0,
                          attempt=0,
                          detail_json=json.dumps({"object_class": "abs_gear", "f_max_n": 10.0})))
    rec.write_private(1, {"seed": 4, "object_class": "abs_gear", "f_break_n": 3.5})
    rec.end()  # no contact reports, no end event, no verdict
    record_episode(rec, "ep_0002_seed5", 6, 3.5)  # peaks up to 5 N against a 3.5 N draw
    assert replay.main([str(tmp_path / "run"), "--out", str(tmp_path / "r")]) == 1
    replayed = {Path(r["bag"]).name: r for r in json.loads((tmp_path / "r" / "replay.json").read_text())}
    assert not replayed["ep_0001_seed4"]["ok"] and replayed["ep_0001_seed4"]["seed"] == 4
    assert any("no 'ended' event" in p for p in replayed["ep_0001_seed4"]["problems"])
    assert any("no verdict" in p for p in replayed["ep_0002_seed5"]["problems"])
    assert replayed["ep_0002_seed5"]["peak_contact_n"] == 5.0 and replayed["ep_0002_seed5"]["ticks"] == 6
    assert replayed["ep_0002_seed5"]["checks"]["commands_complete"] is False  # contact reports, no commands
    assert "FAILED" in (tmp_path / "r" / "replay.md").read_text()
    # two runs with bags of the same name (a sweep's cells): their series stay apart
    record_episode(EpisodeRecorder(tmp_path / "cell2"), "ep_0002_seed5", 4, 3.5)
    assert replay.main([str(tmp_path / "run"), str(tmp_path / "cell2"), "--out", str(tmp_path / "r2"), "--series"]) == 1
    assert sorted(p.name for p in (tmp_path / "r2" / "series").iterdir()) == [
        "cell2__ep_0002_seed5_ticks.csv", "run__ep_0001_seed4_ticks.csv", "run__ep_0002_seed5_ticks.csv"]
    assert "| cell2/ep_0002_seed5 |" in (tmp_path / "r2" / "replay.md").read_text()
    assert replay.main([str(tmp_path / "empty")]) == 2
    assert "no such folder" in capsys.readouterr().err


def test_a_stop_during_the_index_lines_sync_keeps_the_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    """A reader (the graph's driver) may take a line as soon as it is written: a stop landing in
    the sync after it must not cut the line back (CI: a swapped run's second episode was waited
    for, then missing from episodes.jsonl)."""
    import os

    from forgeplus_eval import files

    index = tmp_path / "episodes.jsonl"
    files.append_line(index, '{"seed": 0}\n')

    def interrupted(fd: int) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(files.os, "fsync", interrupted)
    with pytest.raises(KeyboardInterrupt):
        files.append_line(index, '{"seed": 1}\n')
    monkeypatch.setattr(files.os, "fsync", os.fsync)
    assert index.read_text().splitlines() == ['{"seed": 0}', '{"seed": 1}']
