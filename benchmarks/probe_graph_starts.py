"""Start and stop graphs from one process, as a serial sweep's driver does, and count how
long each took to come up and how often the bringup node had to rejoin the domain.

    .venv/bin/python benchmarks/probe_graph_starts.py --cycles 30 --out /tmp/graph_starts.json

Each cycle: the budget setter's graph (the supervisor alone) up, one ``set_budget``, down;
then the whole split graph up and down. A split graph started right after another was
stopped in the same process is where a sweep twice saw its nodes up in 3 s and this
process's participant discovering none of them for 90 s (findings-benchmark, the closing
note of issue 16); ``Graph.wait_until_up`` now rejoins after ``REJOIN_AFTER_S``.
"""
from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from forgeplus_bringup.config import GraphConfig
from forgeplus_bringup.graph import Graph


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cycles", type=int, default=30)
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args()
    rows: list[dict[str, object]] = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.cycles):
            for kind, only in (("supervisor", ("supervisor",)), ("split", ())):
                graph = Graph(GraphConfig(out_dir=str(Path(tmp) / f"{k}-{kind}")), only=only)
                t0 = time.perf_counter()
                error = ""
                try:
                    graph.start()
                    if kind == "supervisor":
                        graph.set_budget("abs_gear")
                except Exception as err:  # a graph that did not come up is what is counted
                    error = f"{type(err).__name__}: {err}"
                up_s = time.perf_counter() - t0
                graph.stop()
                rows.append({"cycle": k, "graph": kind, "up_s": round(up_s, 2), "rejoins": graph.rejoins,
                             "error": error})
                print(f"[{k + 1}/{args.cycles}] {kind}: up in {up_s:.1f} s, {graph.rejoins} rejoin(s)"
                      f"{', ' + error if error else ''}", flush=True)
                args.out.write_text(json.dumps(rows, indent=1))
    split = [r for r in rows if r["graph"] == "split"]
    print(f"{len(split)} split graphs: {sum(1 for r in split if r['rejoins'])} needed a rejoin, "
          f"{sum(1 for r in split if r['error'])} did not come up; slowest {max(r['up_s'] for r in split):.1f} s")


if __name__ == "__main__":
    main()
