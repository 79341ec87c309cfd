"""One progress display for a sweep, whichever workers run it: per-cell counts, episodes per
minute and an ETA. On a terminal, live bars (rich) with each episode's line above them;
elsewhere (a log, CI) one line per event with the same counts."""
from __future__ import annotations

import sys
import time
from collections.abc import Mapping
from typing import Any

__all__ = ["SweepProgress"]


class SweepProgress:
    def __init__(self, totals: Mapping[str, int], already: Mapping[str, int], live: bool | None = None) -> None:
        self.totals = dict(totals)
        self.already = {c: already.get(c, 0) for c in totals}
        self._runs: dict[str, tuple[str, int, str]] = {}  # shard -> (its latest run, episodes, cell)
        self._t0 = time.monotonic()
        self._live = sys.stderr.isatty() if live is None else live
        self._bars: Any = None
        if self._live:
            self._start_bars()

    # ---- counts ---------------------------------------------------------------------
    def done(self, cell: str | None = None) -> int:
        if cell is None:
            return sum(self.done(c) for c in self.totals)
        return self.already[cell] + sum(n for _, n, c in self._runs.values() if c == cell)

    def done_this_run(self) -> int:
        """Episodes done by this run (not counting those resumed)."""
        return self.done() - sum(self.already.values())

    def rate_per_min(self) -> float:
        """Episodes per minute of this run."""
        return 60.0 * self.done_this_run() / max(time.monotonic() - self._t0, 1e-9)

    def eta_s(self) -> float | None:
        rate = self.rate_per_min()
        left = sum(self.totals.values()) - self.done()
        return None if rate <= 0 else 60.0 * left / rate

    def status(self) -> str:
        eta = self.eta_s()
        return (f"{self.done()}/{sum(self.totals.values())} episodes, {self.rate_per_min():.1f}/min, "
                f"ETA {'?' if eta is None else _clock(eta)}")

    # ---- events ---------------------------------------------------------------------
    def event(self, event: Mapping[str, Any]) -> None:
        shard, cell = str(event.get("shard", "")), str(event.get("cell", ""))
        if "episode" in event:
            run, n, _ = self._runs.get(shard, ("", 0, cell))
            n = n + 1 if run == event["run"] else 1  # a retried shard counts from its new run
            self._runs[shard] = (str(event["run"]), n, cell)
            ep = event["episode"]
            verdict = ep["verdict"]
            self._say(f"[{cell} {self.done(cell)}/{self.totals.get(cell, '?')}] seed {ep['seed']}: "
                      f"{'success' if ep['success'] else 'fail'}{' BROKEN' if verdict['broken'] else ''} "
                      f"peak {verdict['peak_contact_n']:.1f} N, decisions {ep['decisions']} | {self.status()}")
        elif "lost" in event:
            lost = event["lost"]
            self._say(f"[{cell}] seed {lost['seed']} LOST to the infrastructure (rerun on a new graph): "
                      f"{lost['error']}")
        elif "retry" in event:
            self._runs.pop(shard, None)
            self._say(f"[{shard}] worker lost, retry {event['retry']}: {event['error']}")
        self._update_bars()

    def failed(self, shard: str, error: str) -> None:
        self._say(f"[{shard}] FAILED for good: {error}")

    def close(self) -> None:
        if self._bars is not None:
            self._bars.stop()
            self._bars = None

    # ---- output ---------------------------------------------------------------------
    def _say(self, line: str) -> None:
        if self._bars is not None:
            self._bars.console.print(line, markup=False, highlight=False)
        else:
            print(line, file=sys.stderr, flush=True)

    def _start_bars(self) -> None:
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

        self._bars = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                              TextColumn("{task.fields[note]}"), console=Console(stderr=True))
        self._bar_ids = {"": self._bars.add_task("all cells", total=sum(self.totals.values()), note="")}
        for cell, total in self.totals.items():
            self._bar_ids[cell] = self._bars.add_task(cell, total=total, note="")
        self._bars.start()
        self._update_bars()

    def _update_bars(self) -> None:
        if self._bars is None:
            return
        eta = self.eta_s()
        self._bars.update(self._bar_ids[""], completed=self.done(),
                          note=f"{self.rate_per_min():.1f} episodes/min, ETA {'?' if eta is None else _clock(eta)}")
        for cell in self.totals:
            self._bars.update(self._bar_ids[cell], completed=self.done(cell))


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"
