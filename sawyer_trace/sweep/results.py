"""The sweep's results: one row per variant, written as ``results.csv`` (and ``results.parquet``), ranked in
``report.md``; each variant's run folder with ``variant.json``, which marks it finished for ``resume``.

A row holds ``id``, the swept keys, the summary metrics flattened to dotted names without the wall-clock
keys (:func:`sawyer_trace.summary.flatten`), then ``ok`` and ``reason``.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sawyer_trace.atomic import atomic_open, atomic_path, prepare_folder
from sawyer_trace.errors import UserError
from sawyer_trace.summary import flatten
from sawyer_trace.sweep.runs import Outcome
from sawyer_trace.sweep.variants import Variant, toml_text

#: The file that marks a variant's run folder finished (written last).
VARIANT_FILE = "variant.json"

#: Metrics every table of report.md shows, after the one it ranks by.
HEADLINE = ("trace.rms_mm", "trace.max_mm", "tracking.rms_mm", "torque.peak_ratio")


def is_number(value: Any) -> bool:
    """A finite int or float (not a bool): a value a metric can be ranked and plotted by."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


@dataclass
class Row:
    """A finished variant: its ``status`` and ``reason`` and the ``summary`` of its run (None: none ran)."""

    variant: Variant
    status: str
    reason: str
    summary: dict | None

    def as_dict(self) -> dict:
        out = {"id": self.variant.id, **self.variant.values}
        if self.summary is not None:
            out.update({k: v for k, v in flatten(self.summary, wall_clock=False).items()
                        if k not in ("ok", "reason")})
        out["ok"] = self.status == "ok"
        out["reason"] = self.reason
        return out


class SweepResults(list):
    """The rows of a sweep as dicts (``id``, the swept keys, the metrics, ``ok``, ``reason``), in variant order.

    ``out_dir`` is the sweep folder (None when nothing was written); :meth:`frame` gives a pandas DataFrame.
    """

    out_dir: Path | None = None
    keys: tuple[str, ...] = ()

    def frame(self) -> Any:
        """The rows as a pandas DataFrame (needs pandas)."""
        try:
            import pandas as pd  # optional
        except ImportError:
            raise UserError("as_frame / frame() need pandas: pip install pandas") from None
        return pd.DataFrame(list(self))


def columns(rows: Sequence[dict], keys: Sequence[str]) -> list[str]:
    """The columns of the results: ``id``, the swept ``keys``, every metric in the order first seen, ``ok``,
    ``reason``."""
    metrics: dict[str, None] = {}
    for row in rows:
        for name in row:
            if name not in ("id", "ok", "reason") and name not in keys:
                metrics.setdefault(name)
    return ["id", *keys, *metrics, "ok", "reason"]


def csv_cell(value: Any) -> str:
    """A value as results.csv writes it (floats with every digit, lists as TOML)."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return toml_text(list(value))
    return str(value)


def write_csv(path: Path, rows: Sequence[dict], columns: Sequence[str]) -> Path:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        writer.writerow([csv_cell(row.get(c)) for c in columns])
    with atomic_open(path, "w", encoding="utf-8", newline="") as handle:
        handle.write(buffer.getvalue())
    return path


def write_parquet(path: Path, rows: Sequence[dict], columns: Sequence[str]) -> Path | None:
    """``results.parquet`` when pyarrow is importable (a column of mixed types is written as text)."""
    try:
        import pyarrow as pa  # optional
        import pyarrow.parquet as pq
    except ImportError:
        return None
    arrays = {}
    for name in columns:
        values = [row.get(name) for row in rows]
        kinds = {type(v) for v in values if v is not None}
        if kinds <= {int, float} and kinds:
            values = [None if v is None else float(v) for v in values] if float in kinds else values
        elif len(kinds) > 1 or kinds & {list, tuple, dict}:
            values = [None if v is None else csv_cell(v) for v in values]
        arrays[name] = pa.array(values)
    table = pa.table(arrays)
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)
    return path


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if value is None:
        return ""
    return str(value).replace("|", "\\|")


def rank_rows(rows: Sequence[dict], rank: str) -> tuple[str, bool, list[dict]]:
    """``rank`` is ``METRIC`` (lower is better) or ``METRIC:max``; the ok rows with a number there, best first."""
    metric, _, order = rank.partition(":")
    if order not in ("", "min", "max"):
        raise UserError(f"--rank {rank!r}: expected METRIC, METRIC:min or METRIC:max")
    higher = order == "max"
    ranked = [r for r in rows if r.get("ok") and is_number(r.get(metric))]
    ranked.sort(key=lambda r: (-r[metric] if higher else r[metric], r["id"]))
    return metric, higher, ranked


def plotted_metrics(rows: Sequence[dict], keys: Sequence[str]) -> tuple[list[str], list[str]]:
    """The numeric metrics of the ok rows (per-joint breakdowns aside): (those that vary, those the same in
    every ok variant)."""
    ok = [r for r in rows if r.get("ok")]
    varying: list[str] = []
    constant: list[str] = []
    for c in columns(ok, keys):
        if c in ("id", "ok", "reason") or c in keys or "_by_joint." in c:
            continue
        values = [r.get(c) for r in ok if is_number(r.get(c))]
        if values:
            (varying if len(set(values)) > 1 else constant).append(c)
    return varying, constant


def write_report(path: Path, rows: Sequence[dict], keys: Sequence[str], rank: str, title: str,
                 interrupted: bool, total: int, plots: Sequence[str]) -> Path:
    metric, higher, ranked = rank_rows(rows, rank)
    failed = [r for r in rows if not r.get("ok")]
    lines = [f"# Sweep: {title}", ""]
    lines.append(f"{len(rows)} of {total} variants finished, {len(rows) - len(failed)} ok, {len(failed)} failed"
                 + (" (interrupted: rerun with --resume to finish)" if interrupted else "") + ".")
    lines.append(f"Swept: {', '.join(keys) or '(nothing)'}. Ranked by `{metric}` "
                 f"({'higher' if higher else 'lower'} is better).")
    lines.append("")
    shown = [metric] + [h for h in HEADLINE if h != metric]

    def table(selection: Sequence[dict]) -> list[str]:
        cols = ["id", *keys, *[c for c in shown if any(c in r for r in rows)]]
        out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
        out += ["| " + " | ".join(_fmt(r.get(c)) for c in cols) + " |" for r in selection]
        return out

    if ranked:
        n = min(5, len(ranked))
        lines += [f"## Best {n}", "", *table(ranked[:n]), "", f"## Worst {n}", "", *table(ranked[::-1][:n]), ""]
    else:
        numeric = sorted({k for r in rows for k, v in r.items() if is_number(v) and k not in keys})
        lines += [f"No ok variant has a number in `{metric}`; numeric metrics: "
                  + (", ".join(f"`{k}`" for k in numeric) or "none") + ".", ""]
    if failed:
        lines += ["## Failed", "", "| id | " + " | ".join(keys) + " | reason |", "|" + "---|" * (len(keys) + 2)]
        lines += ["| " + " | ".join([r["id"], *[_fmt(r.get(k)) for k in keys], _fmt(r["reason"])]) + " |"
                  for r in failed]
        lines.append("")
    if plots:
        lines += ["## Plots", ""] + [f"![{p}]({p})" for p in plots] + [""]
    _, constant = plotted_metrics(rows, keys)
    if constant:
        lines += ["The same in every ok variant (not plotted): "
                  + ", ".join(f"`{c}` = {_fmt(next(r[c] for r in rows if r.get('ok')))}" for c in constant) + ".", ""]
    with atomic_open(path, "w", encoding="utf-8") as handle:
        handle.write("\n".join(lines))
    return path


def write_variant(folder: Path, variant: Variant, outcome: Outcome) -> None:
    """A variant's run folder: its files, then ``variant.json`` (last: it marks the folder finished)."""
    target = prepare_folder(folder / variant.id)
    for name, data in outcome.files.items():
        with atomic_open(target / name, "wb") as handle:
            handle.write(data)
    record = {"id": variant.id, "values": variant.values, "overrides": list(variant.overrides),
              "status": outcome.status, "ok": outcome.ok, "reason": outcome.reason}
    with atomic_open(target / VARIANT_FILE, "w", encoding="utf-8") as handle:
        json.dump(record, handle, indent=2, sort_keys=True, default=str)
        handle.write("\n")


def read_finished(folder: Path, variant: Variant) -> Row | None:
    """The row of a variant finished by an earlier sweep into ``folder`` (None if it is not finished)."""
    try:
        record = json.loads((folder / variant.id / VARIANT_FILE).read_text(encoding="utf-8"))
        summary_path = folder / variant.id / "summary.json"
        summary = json.loads(summary_path.read_text(encoding="utf-8")) if summary_path.exists() else None
    except (OSError, ValueError):
        return None
    if record.get("id") != variant.id or record.get("status") in (None, "error"):
        return None  # errors (bugs, crashed workers) are tried again
    return Row(variant, record["status"], record.get("reason", ""), summary)
