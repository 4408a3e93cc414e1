"""A results table in a few numbers per planner: Table 1's rates with 95 % Wilson intervals.

Rates are over the episodes that started (status "ok"); the windows that could not start (tangible
people inside the robot) and episodes stopped by a physics error are counted in columns of their own.
"""

from __future__ import annotations

import json
from collections import defaultdict
from typing import Any

import numpy as np

from twin.bench.metrics import max_fb
from twin.bench.runner import BENCH_VERSION
from twin.bench.stats import wilson
from twin.bench.windows import split_of

RATES = (
    "success",
    "success_03",
    "coll21_instants",
    "coll31_instants",
    "coll21_steps",
    "coll31_steps",
    "timeout",
    "fb",
    "person_contact",
    "tipped_over",
)


def split_of_row(row: dict[str, Any]) -> str:
    """The row's split: its own field, else its file's (rows written before rows carried it)."""
    return row.get("split") or split_of(row["file"])


Group = tuple[str, bool, str, str, "int | None"]


def group_of(row: dict[str, Any]) -> Group:
    """What one line of a table is over: the split, whether people were tangible, the planner, its
    parameters' hash and the bench version. Rows of one results file that differ in any of these are
    never pooled (`twin bench` writes one version to a file, but files of older twins may mix them)."""
    return (
        split_of_row(row),
        bool(row.get("tangible", False)),
        row["planner"],
        row["params_sha256"],
        row.get("bench_version"),
    )


def sort_key(group: Group) -> tuple:
    """Groups in table order (a row written before rows carried a version sorts as version 0)."""
    return (*group[:4], group[4] or 0)


def _old_version(version: int | None) -> str:
    """' [bench vN]' for rows of another protocol than this twin's, else ''."""
    return "" if version == BENCH_VERSION else f" [bench v{version}]"


def short_label(row_or_entry: dict[str, Any]) -> str:
    """A planner as plots name it: the name, its parameters' hash where it has parameters, "tangible"
    where people were, the split where it is not the test."""
    split = row_or_entry.get("split") or split_of_row(row_or_entry)
    params = row_or_entry.get("params")
    return (
        row_or_entry["planner"]
        + (f" {row_or_entry['params_sha256'][:8]}" if params else "")
        + (" tangible" if row_or_entry.get("tangible") else "")
        + ("" if split == "test" else f" ({split})")
        + _old_version(row_or_entry.get("bench_version"))
    )


def label(entry: dict[str, Any], code: bool = False) -> str:
    """A summary entry's planner as tables name it: the name, its parameters as JSON (in backticks
    with `code`, for Markdown), "tangible people" where they were, and the split where it is not the test."""
    params = json.dumps(entry["params"], sort_keys=True) if entry["params"] else ""
    if params:
        params = f" `{params}`" if code else f" {params}"
    return (
        entry["planner"]
        + params
        + (", tangible people" if entry.get("tangible") else "")
        + ("" if entry["split"] == "test" else f" ({entry['split']} windows)")
        + _old_version(entry.get("bench_version"))
    )


def summarize(rows: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per split and planner (name and parameters' hash): counts, each rate as {k, n, rate, ci95}, maxFB, times.

    Keys are "<planner> <hash[:8]>" on the test split, "<planner> <hash[:8]> (tune)" on the tuning one, with
    " tangible" after the hash for tangible people and " [bench vN]" at the end for rows of another bench
    version than this twin's (`group_of`)."""
    groups: dict[Group, list[dict[str, Any]]] = defaultdict(list)
    for row in rows:
        groups[group_of(row)].append(row)
    out = {}
    for (split, tangible, name, params, version), group in sorted(groups.items(), key=lambda kv: sort_key(kv[0])):
        ran = [r for r in group if r["status"] == "ok"]
        entry: dict[str, Any] = {
            "split": split,
            "tangible": tangible,
            "planner": name,
            "params_sha256": params,
            "params": group[0].get("params", {}),
            "bench_version": version,
            "episodes": len(group),
            "ran": len(ran),
            "cannot_start": sum(r["status"] == "cannot_start" for r in group),
            "physics_error": sum(r["status"] == "physics_error" for r in group),
        }
        for key in RATES:
            entry[key] = _rate(ran, key, lambda r, key=key: bool(r[key]))
        # the paper's success and no physical contact in the whole episode (a robot geom overlapping a person)
        entry["success_no_contact"] = _rate(ran, "person_contact", lambda r: r["success"] and not r["person_contact"])
        entry["obstacle_contact"] = _rate(ran, "obstacle_contact", lambda r: r["obstacle_contact"])
        entry["max_fb"] = max_fb(ran)
        times = [r["time_to_goal_05_s"] for r in ran if r["success"]]
        entry["time_to_goal_s_median"] = float(np.median(times)) if times else None
        plan = [r["plan_ms_p50"] for r in ran if r.get("plan_ms_p50") is not None]
        entry["plan_ms_median"] = float(np.median(plan)) if plan else None
        entry.update(_forecast_means(ran))
        key = f"{name} {params[:8]}" + (" tangible" if tangible else "")
        out[key + ("" if split == "test" else f" ({split})") + _old_version(version)] = entry
    return out


def _rate(ran: list[dict[str, Any]], column: str, counts: Any) -> dict[str, Any]:
    """{k, n, rate, ci95} of the rows for which `counts(row)` holds, over the rows that have `column` (a
    column added later is over the rows written since)."""
    have = [r for r in ran if column in r]
    k = sum(bool(counts(r)) for r in have)
    return {
        "k": k,
        "n": len(have),
        "rate": k / len(have) if have else None,
        "ci95": list(wilson(k, len(have))) if have else None,
    }


def _forecast_means(ran: list[dict[str, Any]]) -> dict[str, float | None]:
    """The episodes' closed-loop forecast errors (metrics.forecast_errors) averaged, ADE also apart for the
    episodes with and without a collision (the paper's rule), so prediction errors can be tied to them."""

    def mean(key: str, rows: list[dict[str, Any]]) -> float | None:
        values = [r[key] for r in rows if r.get(key) is not None]
        return float(np.mean(values)) if values else None

    collided = [r for r in ran if r["coll21_instants"]]
    clear = [r for r in ran if not r["coll21_instants"]]
    return {
        "pred_n": sum(r.get("pred_ade_m") is not None for r in ran),  # the episodes these means are over
        "pred_ade_m": mean("pred_ade_m", ran),
        "pred_fde_m": mean("pred_fde_m", ran),
        "pred_ade_m_collided": mean("pred_ade_m", collided),
        "pred_ade_m_not_collided": mean("pred_ade_m", clear),
    }


def lines(summary: dict[str, dict[str, Any]]) -> list[str]:
    """One line per planner: success, collisions at the instants, timeout, FB as % [95 % CI], maxFB, ms/step."""

    def pct(cell: dict[str, Any]) -> str:
        if cell["rate"] is None:
            return "-"
        low, high = cell["ci95"]
        return f"{100 * cell['rate']:.1f} [{100 * low:.1f}, {100 * high:.1f}]"

    out = []
    for e in summary.values():
        mfb = "-" if e["max_fb"] is None else f"{e['max_fb']:.2f}"
        ms = "-" if e["plan_ms_median"] is None else f"{e['plan_ms_median']:.1f}"
        name = label(e)
        out.append(
            f"{name}: {e['ran']} episodes ({e['cannot_start']} could not start); success "
            f"{pct(e['success'])} %, coll<0.21 {pct(e['coll21_instants'])} %, coll<0.31 "
            f"{pct(e['coll31_instants'])} %, timeout {pct(e['timeout'])} %, FB {pct(e['fb'])} %, maxFB {mfb}, "
            f"{ms} ms/step"
            + ("" if e.get("pred_ade_m") is None else f", forecast ADE {e['pred_ade_m']:.2f} m")
            + ("" if e.get("pred_fde_m") is None else f" FDE {e['pred_fde_m']:.2f} m")
            + (
                f"; success without contact {pct(e['success_no_contact'])} %, knocked over {pct(e['tipped_over'])} %"
                if e.get("tangible")
                else ""
            )
            + (
                f"; touched an obstacle {pct(e['obstacle_contact'])} %"
                if e["split"] == "scenes" and e["obstacle_contact"]["rate"] is not None
                else ""
            )
        )
    return out
