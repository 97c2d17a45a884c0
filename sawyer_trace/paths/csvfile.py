"""Waypoint CSV files: the task-path format written by ``sawyer-trace waypoints``, and CSV sources.

Format: a header line naming the columns, then one waypoint per line.

* ``x, y, z``: position in metres, world frame (required);
* ``qw, qx, qy, qz``: orientation quaternion, MuJoCo order ``w, x, y, z`` (all four or none;
  normalised on reading);
* ``segment``: integer boundary index (``-1`` for the approach);
* ``kind``: ``approach``, ``travel`` or ``trace`` (or their numbers 0, 1, 2).

Column order is free and names are case-insensitive. A written task path has all nine
columns ``x,y,z,qw,qx,qy,qz,kind,segment`` with numbers in Python's shortest round-trip
form, so reading it back gives the same floats.

As a **source** (``source.kind = "csv"``) a file with a ``kind`` column is a complete path and
is used as it is (it needs every column); otherwise its points are trace points, split into
boundaries by ``segment`` (consecutive equal values; all one boundary without the column)
and composed with approach and hover points like any other shape.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sawyer_trace.atomic import atomic_open
from sawyer_trace.errors import UserError, read_input
from sawyer_trace.pathtypes import Kind, TaskPath

COLUMNS = ("x", "y", "z", "qw", "qx", "qy", "qz", "kind", "segment")
_QUAT = ("qw", "qx", "qy", "qz")
_KIND_NAMES = {k.name.lower(): k for k in Kind}


@dataclass(frozen=True, eq=False)
class WaypointTable:
    """The columns of a waypoint CSV: ``position`` ``(N, 3)`` m; ``quat`` ``(N, 4)`` (w, x, y, z) or
    None; ``segment`` ``(N,)`` or None; ``kind`` ``(N,)`` int8 or None."""

    position: np.ndarray
    quat: np.ndarray | None
    segment: np.ndarray | None
    kind: np.ndarray | None


def write_task_path_csv(path_data: TaskPath, destination: str | Path) -> Path:
    """Write ``x,y,z,qw,qx,qy,qz,kind,segment`` (atomically) and return the destination."""
    destination = Path(destination)
    with atomic_open(destination, "w", newline="") as handle:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(COLUMNS)
        for p, q, k, s in zip(path_data.position.tolist(), path_data.quat.tolist(),
                              path_data.kind.tolist(), path_data.segment.tolist()):
            writer.writerow([repr(v) for v in p] + [repr(v) for v in q] + [Kind(k).name.lower(), s])
    return destination


def _number(text: str, file: Path, line: int, column: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise UserError(f"column {column}: {text.strip()!r} is not a number", file=file, field=f"line {line}") from None
    if not math.isfinite(value):
        raise UserError(f"column {column}: {text.strip()!r} is not a finite number", file=file, field=f"line {line}")
    return value


def _kind(text: str, file: Path, line: int) -> int:
    key = text.strip().lower()
    if key in _KIND_NAMES:
        return int(_KIND_NAMES[key])
    if key in {str(int(k)) for k in Kind}:
        return int(key)
    raise UserError(f"column kind: {text.strip()!r} is not valid; valid: approach, travel, trace (or 0, 1, 2)",
                    file=file, field=f"line {line}")


def read_waypoint_table(source: str | Path) -> WaypointTable:
    """Read and check a waypoint CSV; any problem is a one-line :class:`UserError` naming the line."""
    file = Path(source)
    text = read_input(file, "CSV", field="source.csv")
    rows = [row for row in csv.reader(text.splitlines()) if row and any(cell.strip() for cell in row)]
    if not rows:
        raise UserError("CSV file is empty; expected a header line such as x,y,z", file=file, field="source.csv")
    header = [cell.strip().lower() for cell in rows[0]]
    unknown = [h for h in header if h not in COLUMNS]
    if unknown or len(set(header)) != len(header):
        problem = f"unknown column {unknown[0]!r}" if unknown else "a column is named twice"
        raise UserError(f"header: {problem}; valid columns: {', '.join(COLUMNS)}", file=file, field="line 1")
    missing = [c for c in ("x", "y", "z") if c not in header]
    if missing:
        raise UserError(f"header lacks column {missing[0]}; x, y and z are required", file=file, field="line 1")
    quat_present = [c in header for c in _QUAT]
    if any(quat_present) and not all(quat_present):
        raise UserError("header: give all of qw, qx, qy, qz or none", file=file, field="line 1")
    if len(rows) == 1:
        raise UserError("CSV file has a header but no waypoints", file=file, field="source.csv")
    index = {name: i for i, name in enumerate(header)}
    position, quat, segment, kind = [], [], [], []
    for offset, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise UserError(f"expected {len(header)} values, got {len(row)}", file=file, field=f"line {offset}")
        position.append([_number(row[index[c]], file, offset, c) for c in ("x", "y", "z")])
        if all(quat_present):
            q = [_number(row[index[c]], file, offset, c) for c in _QUAT]
            norm = math.sqrt(sum(v * v for v in q))
            if norm < 1e-9:
                raise UserError("quaternion qw,qx,qy,qz is zero", file=file, field=f"line {offset}")
            quat.append([v / norm for v in q])
        if "segment" in index:
            value = _number(row[index["segment"]], file, offset, "segment")
            if value != int(value):
                raise UserError(f"column segment: {value!r} is not an integer", file=file, field=f"line {offset}")
            segment.append(int(value))
        if "kind" in index:
            kind.append(_kind(row[index["kind"]], file, offset))
    return WaypointTable(position=np.array(position, dtype=float),
                         quat=np.array(quat, dtype=float) if quat else None,
                         segment=np.array(segment, dtype=np.int64) if "segment" in index else None,
                         kind=np.array(kind, dtype=np.int8) if "kind" in index else None)


def read_task_path_csv(source: str | Path) -> TaskPath:
    """Read a complete task path (all nine columns) back; ``reference`` is ``None``."""
    return task_path_from_table(read_waypoint_table(source), source)


def task_path_from_table(table: WaypointTable, source: str | Path) -> TaskPath:
    """A complete task path from a table with all nine columns (``source`` names the file in errors)."""
    if table.quat is None or table.kind is None or table.segment is None:
        raise UserError(f"a task path needs every column: {','.join(COLUMNS)}", file=source, field="line 1")
    return TaskPath(position=table.position, quat=table.quat, kind=table.kind, segment=table.segment)


def split_segments(table: WaypointTable) -> list[slice]:
    """Slices of consecutive rows with the same ``segment`` value (one slice without the column)."""
    n = len(table.position)
    if table.segment is None:
        return [slice(0, n)]
    cuts = np.nonzero(np.diff(table.segment) != 0)[0] + 1
    bounds = np.concatenate([[0], cuts, [n]])
    return [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]
