"""A local pool worker: ``python -m forgeplus_eval.shard_worker FOLDER`` reads a shard's work
folder per line on stdin and runs it (:func:`forgeplus_eval.runners.serve`), its graphs under
FOLDER; the shards' events and its ``done``/``failed`` on stdout as JSON lines."""
from __future__ import annotations

import json
import os
import signal
import sys
from pathlib import Path
from typing import Any

from .runners import serve


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m forgeplus_eval.shard_worker FOLDER  (work folders on stdin)", file=sys.stderr)
        return 2
    # SIGTERM (the driver stopping, or dying): leave through the graph's clean stop
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(128 + signal.SIGTERM))
    # the messages own stdout; whatever else writes there (rcl, C code) goes to the log instead
    out = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)

    def emit(message: dict[str, Any]) -> None:
        out.write(json.dumps(message) + "\n")

    return serve(Path(args[0]), sys.stdin, emit)


if __name__ == "__main__":
    sys.exit(main())
