"""A local pool worker: ``python -m forgeplus_eval.shard_worker FOLDER`` runs the shard of
``FOLDER/task.json`` (:mod:`forgeplus_eval.runners`), its events on stdout as JSON lines."""
from __future__ import annotations

import json
import os
import signal
import sys
from pathlib import Path
from typing import Any

from .runners import worker_main


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m forgeplus_eval.shard_worker FOLDER", file=sys.stderr)
        return 2
    # SIGTERM (the driver stopping, or dying): leave through the graph's clean stop
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(128 + signal.SIGTERM))
    # the events own stdout; whatever else writes there (rcl, C code) goes to the log instead
    events = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)

    def emit(event: dict[str, Any]) -> None:
        events.write(json.dumps(event) + "\n")

    return worker_main(Path(args[0]), emit)


if __name__ == "__main__":
    sys.exit(main())
