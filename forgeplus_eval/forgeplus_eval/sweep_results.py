"""The merged results of one sweep under ``--out``, whichever workers ran its shards.

- ``journal.jsonl``: one line per episode committed (its whole record), appended after its bag
  is in place and synced: what ``--resume`` reads. An episode is in the results once, or not
  at all: a shard's episodes are committed only when the shard has finished, and a bag left
  behind by a crash between the two steps is replaced when its episode is run again.
- ``<cell>/ep_<i>_seed<seed>/``: episode i's bag (i from 1, seed ``--seed + i - 1``), and
  ``<cell>/episodes.jsonl``: the evaluator's index of them, in seed order.
- ``sweep.json`` / ``.csv`` / ``.md``: the config, a row per cell, every episode, the episodes
  lost to the infrastructure (rerun), the shards that failed for good, those run again after
  their worker died (and how often), and the timing.
- ``shards/<shard>/``: each shard's work folders (its graphs' logs).

A write here that fails for space or permission raises :class:`~.errors.StorageError` (the sweep
stops; ``--resume`` continues it once the folder is writable): a journal line is written whole
or not at all, a result file is replaced whole or kept as it was, and no ``*.tmp`` is left.
"""
from __future__ import annotations

import contextlib
import json
import shutil
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from .bag_files import move_bag
from .errors import EvalError, StorageError
from .files import append_line, write_atomic
from .cells import Cell
from .shards import summary

__all__ = ["RUNNER_KEYS", "SweepResults", "read_journal"]

# how a sweep is run, not what it measures: may differ between a run and its --resume (base_url: where
# the backend's server listens, e.g. a local model server on a new port each run; --model names what it serves;
# preset and scale: a preset's group is a sweep of its own cells)
RUNNER_KEYS = frozenset({"out", "resume", "overwrite", "workers", "ray", "ray_node_ip", "shard_size", "retries", "restarts",
                         "quick", "episodes", "base_url", "preset", "scale"})


def read_journal(journal: Path) -> list[dict[str, Any]]:
    """The records of a sweep's ``journal.jsonl`` in order (none if it does not exist); a line
    that does not parse (the last line of a run killed while writing it) is skipped."""
    records = []
    for line in (journal.read_text().splitlines() if journal.exists() else []):
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return records


class SweepResults:
    def __init__(self, out: Path, config: dict[str, Any], cells: Sequence[Cell],
                 row: Callable[[str, list[dict[str, Any]]], dict[str, Any]],
                 write_tables: Callable[[Path, list[dict[str, Any]]], None]) -> None:
        self.out = Path(out)
        self.config = config
        self.cells = list(cells)
        self._row = row
        self._write_tables = write_tables
        self.records: dict[tuple[str, int], dict[str, Any]] = {}
        self.lost: list[dict[str, Any]] = []
        self.failed: list[dict[str, str]] = []
        self.timing: dict[str, Any] = {}
        self.rows: list[dict[str, Any]] = []  # a row per cell with episodes, as the last write() wrote them
        self.budgets: dict[str, dict[str, Any]] = {}  # the budget setter's answer per class, asked once
        self.retries: dict[str, int] = {}  # shard -> how often it was run again after its worker died

    @property
    def journal(self) -> Path:
        return self.out / "journal.jsonl"

    def open(self, resume: bool, overwrite: bool = False) -> int:
        """Start the results (``resume``: continue those already in ``out``; ``overwrite``:
        replace the sweep ``out`` holds); how many episodes were there already."""
        if resume and overwrite:
            raise EvalError("--resume continues the sweep in --out, --overwrite replaces it: not both")
        held = self.journal.exists() or (self.out / "sweep.json").exists()
        if not resume:
            if held and not overwrite:
                raise EvalError(f"{self.out} holds a sweep already; --resume continues it, --overwrite replaces it, "
                                "or choose another --out")
            if held:  # a sweep's folder (only such a folder is removed)
                shutil.rmtree(self.out)
            self.out.mkdir(parents=True, exist_ok=True)
            return 0
        if not (self.out / "sweep.json").exists():
            raise EvalError(f"nothing to resume in {self.out} (no sweep.json)")
        before = json.loads((self.out / "sweep.json").read_text())
        was = before["config"]
        differ = sorted(k for k in set(was) | set(self.config) if k not in RUNNER_KEYS and was.get(k) != self.config.get(k))
        if differ:
            changes = ", ".join(f"{k} was {was.get(k)!r}, now {self.config.get(k)!r}" for k in differ)
            raise EvalError(f"--resume with another sweep in {self.out}: {changes}")
        _cut_torn_line(self.journal)  # a driver killed mid-line: the next line starts on its own
        self.lost = list(before.get("lost_to_infrastructure", []))
        self.budgets = dict(before.get("budgets", {}))  # a resumed sweep keeps the budgets it ran with
        names = {c.name for c in self.cells}
        for record in read_journal(self.journal):
            bag = self.out / record["cell"] / record["verdict"]["bag"]
            if record["cell"] in names and (bag / "metadata.yaml").exists():
                self.records[(record["cell"], int(record["seed"]))] = record
        return len(self.records)

    def done_seeds(self, cell: Cell) -> set[int]:
        name = cell.name
        return {seed for (c, seed) in self.records if c == name}

    def commit(self, result: dict[str, Any], work_dir: Path) -> list[dict[str, Any]]:
        """Move a finished shard's bags into place and journal its episodes; their summaries."""
        self.lost += result["lost"]
        done = []
        for record in result["records"]:
            name, seed = record["cell"], int(record["seed"])
            if (name, seed) in self.records:  # a shard run twice (e.g. a retry racing its first try)
                continue
            index = seed - int(self.config["seed"]) + 1
            final = f"ep_{index:04d}_seed{seed}"
            dest = self.out / name / final
            if dest.exists():  # left by a crash after the move, before the journal line
                shutil.rmtree(dest)
            with _storage():  # a bag moved but not journaled is replaced when its episode runs again
                dest.parent.mkdir(parents=True, exist_ok=True)
                move_bag(Path(work_dir) / record["bag"], dest)  # the .mcap inside renamed with it
                record = {**record, "bag": f"{name}/{final}",
                          "verdict": {**record["verdict"], "episode": final, "bag": final}}
                append_line(self.journal, json.dumps(record, sort_keys=True) + "\n")
            self.records[(name, seed)] = record
            done.append(summary(record))
        return done

    def fail(self, shard_id: str, error: str) -> None:
        self.failed.append({"shard": shard_id, "error": error})

    def ordered(self, cell: Cell) -> list[dict[str, Any]]:
        name = cell.name
        return [self.records[k] for k in sorted(k for k in self.records if k[0] == name)]

    def write(self) -> None:
        """Rewrite every result file from the committed episodes (cells in order, seeds in order)."""
        rows: list[dict[str, Any]] = []
        episodes: list[dict[str, Any]] = []
        for cell in self.cells:
            records = self.ordered(cell)
            if not records:
                continue
            rows.append(self._row(cell.name, records))
            episodes += [summary(r) for r in records]
            index = "".join(json.dumps(r["verdict"], sort_keys=True) + "\n" for r in records)
            with _storage():
                write_atomic(self.out / cell.name / "episodes.jsonl", index)
        self.rows = rows
        body = {"config": self.config, "budgets": self.budgets, "cells": rows, "episodes": episodes,
                "lost_to_infrastructure": self.lost, "failed_shards": self.failed,
                "retried_shards": dict(sorted(self.retries.items())),
                "timing": self.timing}
        with _storage():
            write_atomic(self.out / "sweep.json", json.dumps(body, indent=1))
            self._write_tables(self.out, rows)


@contextlib.contextmanager
def _storage() -> Iterator[None]:
    """An OSError in here for space or permission as the :class:`~.errors.StorageError` it is."""
    try:
        yield
    except OSError as err:
        storage = StorageError.from_os_error(err)
        if storage is None:
            raise
        raise storage from err


def _cut_torn_line(journal: Path) -> None:
    """Cut ``journal`` back to its last whole line (a line is appended whole or not at all, but a
    driver killed mid-write leaves part of one)."""
    if not journal.exists():
        return
    data = journal.read_bytes()
    if data and not data.endswith(b"\n"):
        with _storage(), open(journal, "r+b") as f:
            f.truncate(data.rfind(b"\n") + 1)
