"""Result tables as files to plot and to read: ``<stem>.csv`` and ``<stem>.md``.

An interval is two numeric columns of a row, ``<rate>_ci95_lo`` and ``<rate>_ci95_hi`` (the
csv and the json keep numbers); a markdown table shows the pair as one column ``<rate>_ci95``,
``lo-hi`` to three decimals, as the row holds them (:func:`md_columns`, :func:`md_value`).
"""
from __future__ import annotations

import csv
import io
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from .files import write_atomic

__all__ = ["CI", "md_columns", "md_value", "write_tables"]

CI = "_ci95"  # the suffix of an interval's column: <rate>_ci95_lo, <rate>_ci95_hi; in markdown <rate>_ci95


def md_columns(columns: Sequence[str]) -> list[str]:
    """``columns`` as a markdown table shows them: each ``<x>_ci95_lo``, ``<x>_ci95_hi`` pair one
    column ``<x>_ci95`` (where the ``_lo`` column stood)."""
    out = []
    for c in columns:
        if c.endswith(CI + "_lo") and c[:-3] + "_hi" in columns:
            out.append(c[:-3])
        elif not (c.endswith(CI + "_hi") and c[:-3] + "_lo" in columns):
            out.append(c)
    return out


def md_value(row: Mapping[str, Any], column: str) -> str:
    """A markdown table's entry: the row's value (``-`` for none), an interval column (``<x>_ci95``)
    as ``lo-hi`` of the row's ``<x>_ci95_lo`` and ``<x>_ci95_hi``."""
    if column not in row and column.endswith(CI):
        lo, hi = row.get(column + "_lo"), row.get(column + "_hi")
        return "-" if lo is None or hi is None else f"{float(lo):.3f}-{float(hi):.3f}"
    value = row[column]
    return "-" if value is None else str(value)


def write_tables(out: Path, stem: str, columns: Sequence[str], rows: Sequence[Mapping[str, Any]],
                 preamble: str = "") -> list[str]:
    """Write ``rows`` (``columns`` of each) to ``out/<stem>.csv`` and as a markdown table
    (:func:`md_columns`: an interval as one column), after ``preamble`` and a blank line if given,
    to ``out/<stem>.md``, each whole or not at all (:func:`~.files.write_atomic`); the table's lines."""
    table = io.StringIO(newline="")
    w = csv.DictWriter(table, fieldnames=list(columns))
    w.writeheader()
    w.writerows(rows)
    write_atomic(out / f"{stem}.csv", table.getvalue())
    shown = md_columns(columns)
    lines = ["| " + " | ".join(shown) + " |", "|" + "---|" * len(shown)]
    lines += ["| " + " | ".join(md_value(r, c) for c in shown) + " |" for r in rows]
    write_atomic(out / f"{stem}.md", (f"{preamble}\n\n" if preamble else "") + "\n".join(lines) + "\n")
    return lines
