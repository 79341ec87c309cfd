"""The oracle's tables (:mod:`.oracle`): each selector's regret and the confusion matrices.

- **Regret** of a selector: of its decision points where some action works (*solvable*), the
  share where its choice was not one of them, with a Wilson 95% interval. Decision points where
  no action works are counted apart (nothing on the menu would have saved the episode there).
- **Confusion matrices**: fault family x the action chosen, a matrix per selector; beside them the
  oracle's own, fault family x the actions that work (a decision point may have several), and the
  oracle's pick (the working action whose episode ended soonest).

Selectors run on the same seeds meet the same decision point wherever their episodes agree up
to it (a first decision, always: the selector has not acted yet). Such a point is one state of
the world, not one per selector: the oracle's own tables count it once (:func:`distinct_points`),
and two selectors' regrets are compared as pairs on the points both met (:func:`regret_pairs`,
the exact McNemar test of :mod:`.pairs`).

Written to ``oracle.md`` and ``oracle.json`` in the oracle's folder, from its ``oracle.jsonl``.
"""
from __future__ import annotations

import json
from collections import Counter, defaultdict
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from .files import write_atomic
from .intervals import wilson_interval
from .pairs import mcnemar_exact
from .sweep_results import read_journal

__all__ = ["confusion", "distinct_points", "family", "point_key", "read_points", "regret_pairs", "regret_rows",
           "write_oracle_tables"]

NOTHING = "(none works)"


def read_points(folder: Path) -> list[dict[str, Any]]:
    """The decision points of an oracle run (a torn last line, of a run killed, skipped)."""
    return read_journal(folder / "oracle.jsonl")


def family(point: Mapping[str, Any]) -> str:
    """The decision point's fault family and gripper, a row of the matrices."""
    fault = point.get("fault") or {}
    return f"{fault.get('family', '?')} ({point.get('gripper', '?')})"


def signature_class(point: Mapping[str, Any]) -> str:
    """A coarse class of the decision's recorded signature (what a selector could tell apart):
    the failure, the axial and lateral patterns, whether there was force and whether the part
    slipped; ``(not recorded)`` for a decision the slow layer did not see (a fixed action)."""
    text = str(point.get("signature", ""))
    if not text:
        return "(not recorded)"
    fields = dict(f.split("=", 1) for f in text.split()[1:] if "=" in f)
    peak = float(fields.get("peak_axial", "0N").rstrip("N") or 0.0)
    lateral = fields.get("lateral", "?")
    return (f"{text.split()[0]} axial={fields.get('axial', '?')} lateral={'none' if lateral == 'none' else 'biased'} "
            f"{'force' if peak >= 0.5 else 'no-force'}{' slip' if fields.get('slip_events', '0') != '0' else ''}")


def oracle_pick(point: Mapping[str, Any]) -> str:
    """The working action whose branch ended soonest (fewest ticks), or :data:`NOTHING`."""
    works = list(point.get("works", []))
    if not works:
        return NOTHING
    return str(min(works, key=lambda a: (int(point["actions"][a]["ticks"]), str(a))))


def point_key(point: Mapping[str, Any]) -> tuple[Any, ...]:
    """What makes two selectors' decision points one state of the world: the same parts and
    fault (the cell without its budget and selector), seed, attempt and recorded signature,
    and every branch ending the same (its ticks, peak and outcome, to the bit)."""
    cell = str(point["cell"]).split("-", 2)[-1]
    branches = tuple(sorted((a, int(b["ticks"]), float(b["peak_contact_n"]), bool(b["success"]))
                            for a, b in point["actions"].items()))
    return (cell, int(point["seed"]), int(point["attempt"]), str(point.get("signature", "")), branches)


def distinct_points(points: Iterable[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    """Each decision point once, however many selectors met it (the first met, in order)."""
    seen: dict[tuple[Any, ...], Mapping[str, Any]] = {}
    for p in points:
        seen.setdefault(point_key(p), p)
    return list(seen.values())


def regret_pairs(points: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Every two selectors on the solvable decision points both met: how often only the first's
    choice worked, only the second's, and the exact McNemar p of those discordant pairs."""
    by: dict[str, dict[tuple[Any, ...], bool]] = defaultdict(dict)
    for p in points:
        if p["works"]:
            by[str(p["selector"])][point_key(p)] = bool(p["chosen_works"])
    rows = []
    names = sorted(by)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            common = by[a].keys() & by[b].keys()
            only_a = sum(1 for k in common if by[a][k] and not by[b][k])
            only_b = sum(1 for k in common if by[b][k] and not by[a][k])
            rows.append({"a": a, "b": b, "points": len(common), "only_a": only_a, "only_b": only_b,
                         "p_value": round(mcnemar_exact(only_a, only_b), 4)})
    return rows


def regret_rows(points: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """A row per selector: decision points, solvable ones, regret with its interval."""
    by: dict[str, list[Mapping[str, Any]]] = defaultdict(list)
    for p in points:
        by[str(p["selector"])].append(p)
    rows = []
    for selector in sorted(by):
        ps = by[selector]
        solvable = [p for p in ps if p["works"]]
        missed = sum(1 for p in solvable if not p["chosen_works"])
        lo, hi = wilson_interval(missed, len(solvable))
        rows.append({"selector": selector, "decision_points": len(ps), "solvable": len(solvable),
                     "none_works": len(ps) - len(solvable), "chosen_works": sum(1 for p in solvable if p["chosen_works"]),
                     "regret": round(missed / len(solvable), 3) if solvable else None,
                     "regret_ci95_lo": round(lo, 3), "regret_ci95_hi": round(hi, 3),
                     "episodes": len({(p["cell"], p["seed"]) for p in ps})})
    return rows


def confusion(points: Iterable[Mapping[str, Any]], column: str) -> dict[str, Counter[str]]:
    """fault family -> Counter of ``column``: "chosen", "works" (each working action) or "pick"."""
    out: dict[str, Counter[str]] = defaultdict(Counter)
    for p in points:
        row = out[family(p)]
        if column == "works":
            row.update(p["works"] or [NOTHING])
        elif column == "pick":
            row[oracle_pick(p)] += 1
        else:
            row[str(p[column])] += 1
    return dict(out)


def _matrix_md(title: str, matrix: Mapping[str, Counter[str]], actions: Sequence[str], totals: Mapping[str, int]) -> list[str]:
    cols = [a for a in actions if any(matrix[f][a] for f in matrix)]
    lines = [f"**{title}**", "", "| fault (gripper) | decision points | " + " | ".join(cols) + " |",
             "|---|---|" + "---|" * len(cols)]
    for fam in sorted(matrix):
        lines.append(f"| {fam} | {totals.get(fam, 0)} | " + " | ".join(str(matrix[fam][a] or "") for a in cols) + " |")
    return [*lines, ""]


def _signature_md(points: Sequence[Mapping[str, Any]]) -> list[str]:
    """Signature class x fault family, and what works from each class: what a selector that sees
    only the signature could tell apart, and what it should then choose."""
    seen = [p for p in points if p.get("signature")]
    if not seen:
        return []
    families = sorted({str((p.get("fault") or {}).get("family", "?")) for p in seen})
    by: dict[str, list[Mapping[str, Any]]] = defaultdict(list)
    for p in seen:
        by[signature_class(p)].append(p)
    from forgeplus_control.primitives import MENU

    lines = ["## What the signature shows", "",
             "Distinct decision points whose signature the slow layer recorded, by a coarse class of the signature: how "
             "many of each fault family fell in it, and how often each action works from it.", "",
             "| signature | points | " + " | ".join(families) + " | " + " | ".join(f"{a} works" for a in MENU) + " |",
             "|---|---|" + "---|" * (len(families) + len(MENU))]
    for cls in sorted(by, key=lambda c: -len(by[c])):
        ps = by[cls]
        fam = Counter(str((p.get("fault") or {}).get("family", "?")) for p in ps)
        works = Counter(a for p in ps for a in p["works"])
        lines.append(f"| {cls} | {len(ps)} | " + " | ".join(str(fam[f] or "") for f in families) + " | "
                     + " | ".join(str(works[a] or "") for a in MENU) + " |")
    return [*lines, ""]


def write_oracle_tables(folder: Path) -> dict[str, Any]:
    """``oracle.md`` and ``oracle.json`` from the folder's ``oracle.jsonl`` (and its episodes' file)."""
    from forgeplus_control.primitives import MENU

    points = read_points(folder)
    episodes = read_journal(folder / "oracle_episodes.jsonl")
    not_reproduced = [e for e in episodes if not e.get("reproduced")]
    config_path = folder / "oracle_config.json"
    config = json.loads(config_path.read_text()) if config_path.exists() else {}
    scope = ("every decision point" if config.get("max_attempt") is None
             else f"the decision points of attempts 1-{config['max_attempt']} only (each replay stopped there, its "
                  "decision windows checked against the record to the bit)")
    regrets = regret_rows(points)
    actions = [*MENU, NOTHING]
    lines = ["# The oracle: the best action of every decision point, by simulation", "",
             f"- Episodes branched: {len(episodes)}; reproduced bit for bit: {len(episodes) - len(not_reproduced)}"
             + (f"; **not reproduced: {len(not_reproduced)}** (their decision points are left out)" if not_reproduced else ""),
             f"- Scope: {scope}; results: {config.get('results', '?')}",
             f"- Decision points: {len(points)}; branches: each menu action from the copied episode to its end, every "
             "later decision of the branch answered by the same action; an action works where the task ends done and the "
             "part unbroken.",
             "- Regret: of the decision points where some action works, the share where the selector's choice did not "
             "(Wilson 95% interval).", "",
             "| selector | episodes | decision points | solvable | none works | chosen works | regret | regret_ci95 |",
             "|---|---|---|---|---|---|---|---|"]
    for r in regrets:
        reg = "-" if r["regret"] is None else f"{r['regret']:.3f}"
        lines.append(f"| {r['selector']} | {r['episodes']} | {r['decision_points']} | {r['solvable']} | {r['none_works']} | "
                     f"{r['chosen_works']} | {reg} | {r['regret_ci95_lo']:.3f}-{r['regret_ci95_hi']:.3f} |")
    pairs = regret_pairs(points)
    if pairs:
        lines += ["", "Pairs: two selectors on the solvable decision points both met (the same state of the world); only "
                  "the points where one selector's choice worked and the other's did not enter the exact McNemar test.", "",
                  "| selector a | selector b | common points | only a works | only b works | p |", "|---|---|---|---|---|---|"]
        lines += [f"| {r['a']} | {r['b']} | {r['points']} | {r['only_a']} | {r['only_b']} | {r['p_value']:.3g} |"
                  for r in pairs]
    distinct = distinct_points(points)
    own_totals = Counter(family(p) for p in distinct)
    lines += ["", "## The oracle's own", "",
              f"Each decision point once: {len(distinct)} distinct of the {len(points)} the selectors met (a point two "
              "selectors met in the same state is counted once).", ""]
    lines += _matrix_md("Actions that work (a decision point counts once for each)", confusion(distinct, "works"), actions,
                        own_totals)
    lines += _matrix_md("The oracle's pick (the working action whose episode ended soonest)", confusion(distinct, "pick"),
                        actions, own_totals)
    lines += _signature_md(distinct)
    lines += ["## What each selector chose", ""]
    by_selector: dict[str, list[Mapping[str, Any]]] = defaultdict(list)
    for p in points:
        by_selector[str(p["selector"])].append(p)
    matrices: dict[str, Any] = {}
    for selector in sorted(by_selector):
        ps = by_selector[selector]
        m = confusion(ps, "chosen")
        matrices[selector] = {f: dict(c) for f, c in m.items()}
        lines += _matrix_md(selector, m, actions, Counter(family(p) for p in ps))
    if not_reproduced:
        lines += ["## Not reproduced", ""]
        lines += [f"- {e['cell']} seed {e['seed']}: {'; '.join(e.get('differences', []))}" for e in not_reproduced]
    write_atomic(folder / "oracle.md", "\n".join(lines) + "\n")
    summary = {"episodes": len(episodes), "not_reproduced": len(not_reproduced), "decision_points": len(points),
               "distinct_decision_points": len(distinct), "regret": regrets, "regret_pairs": pairs,
               "works": {f: dict(c) for f, c in confusion(distinct, "works").items()},
               "pick": {f: dict(c) for f, c in confusion(distinct, "pick").items()}, "chosen": matrices}
    write_atomic(folder / "oracle.json", json.dumps(summary, indent=1, sort_keys=True))
    return summary
