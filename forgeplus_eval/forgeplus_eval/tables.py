"""Result tables as files to plot and to read: ``<stem>.csv`` and ``<stem>.md``."""
from __future__ import annotations

import csv
import io
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from .files import write_atomic

__all__ = ["write_tables"]


def write_tables(out: Path, stem: str, columns: Sequence[str], rows: Sequence[Mapping[str, Any]],
                 preamble: str = "") -> list[str]:
    """Write ``rows`` (``columns`` of each) to ``out/<stem>.csv`` and as a markdown table,
    after ``preamble`` and a blank line if given, to ``out/<stem>.md``, each whole or not at all
    (:func:`~.files.write_atomic`); the table's lines."""
    table = io.StringIO(newline="")
    w = csv.DictWriter(table, fieldnames=list(columns))
    w.writeheader()
    w.writerows(rows)
    write_atomic(out / f"{stem}.csv", table.getvalue())
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join("-" if r[c] is None else str(r[c]) for c in columns) + " |" for r in rows]
    write_atomic(out / f"{stem}.md", (f"{preamble}\n\n" if preamble else "") + "\n".join(lines) + "\n")
    return lines
