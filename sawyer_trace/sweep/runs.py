"""One variant run exactly as ``sawyer-trace run`` runs it, in any process: its :class:`Outcome` carries the
files of its run folder as bytes, so the driver writes them (a worker needs no shared file system)."""

from __future__ import annotations

import json
import shutil
import tempfile
import traceback
from dataclasses import dataclass, field
from pathlib import Path

from sawyer_trace.cores import Parallelism
from sawyer_trace.errors import UserError
from sawyer_trace.runner import run_scenario
from sawyer_trace.scenario import LoadedScenario

#: How a run in a worker process may use the cores: one thread (the workers' pool fills the cores already).
WORKER_PARALLELISM = Parallelism(pipeline=False)


@dataclass
class Outcome:
    """What running a variant returned: ``status`` ``ok`` | ``failed`` (the run stopped: diverged, a MuJoCo
    warning, a timeout) | ``bad_input`` | ``error`` (a bug: ``detail`` holds the traceback); ``files``
    (relative name -> bytes) of its run folder."""

    id: str
    status: str
    reason: str = ""
    files: dict[str, bytes] = field(default_factory=dict)
    detail: str = ""

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def summary(self) -> dict | None:
        raw = self.files.get("summary.json")
        return None if raw is None else json.loads(raw)


def _read_tree(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _remove_tree(folder: Path) -> None:
    """Remove ``folder`` whole, even when Ctrl-C lands meanwhile (then re-raised once it is gone)."""
    interrupted = False
    for _ in range(5):
        try:
            shutil.rmtree(folder, ignore_errors=True)
            break
        except KeyboardInterrupt:
            interrupted = True
    if interrupted:
        raise KeyboardInterrupt


def run_one(vid: str, loaded: LoadedScenario, scratch: str | None, parallel: Parallelism) -> Outcome:
    """Run one variant exactly as ``sawyer-trace run`` would, in a private temporary folder (in ``scratch``;
    None: the system's), using the cores as ``parallel`` says; return its files."""
    tmp = None
    try:
        tmp = Path(tempfile.mkdtemp(prefix="sawyer-trace-sweep-", dir=scratch))
        result = run_scenario(loaded, tmp / "run", progress=False, parallel=parallel)
        files = _read_tree(tmp / "run")
    except UserError as error:
        return Outcome(vid, "bad_input", str(error))
    except Exception as error:  # noqa: BLE001 - a bug in one variant must not cost the others; the traceback travels along
        return Outcome(vid, "error", f"{type(error).__name__}: {' '.join(str(error).split())}",
                       detail=traceback.format_exc())
    finally:
        if tmp is not None:
            _remove_tree(tmp)
    ok = result.outcome.ok
    return Outcome(vid, "ok" if ok else "failed", "" if ok else result.outcome.reason, files)
