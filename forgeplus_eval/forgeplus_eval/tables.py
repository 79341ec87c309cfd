"""Result tables as files to plot and to read: ``<stem>.csv`` and ``<stem>.md``."""
from __future__ import annotations

import csv
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

__all__ = ["write_tables"]


def write_tables(out: Path, stem: str, columns: Sequence[str], rows: Sequence[Mapping[str, Any]],
                 preamble: str = "") -> list[str]:
    """Write ``rows`` (``columns`` of each) to ``out/<stem>.csv`` and as a markdown table,
    after ``preamble`` and a blank line if given, to ``out/<stem>.md``; the table's lines."""
    out.mkdir(parents=True, exist_ok=True)
    with open(out / f"{stem}.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(columns))
        w.writeheader()
        w.writerows(rows)
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join("-" if r[c] is None else str(r[c]) for c in columns) + " |" for r in rows]
    (out / f"{stem}.md").write_text((f"{preamble}\n\n" if preamble else "") + "\n".join(lines) + "\n")
    return lines
