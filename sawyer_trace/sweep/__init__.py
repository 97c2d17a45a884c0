"""Many runs at once: a grid or random sample of scenario variants, on every core or on a Ray cluster.

A *variant* is the scenario with some keys overridden (``--grid KEY=V1,V2``, ``--random KEY=LO:HI``, on
top of the sweep's own ``--set`` overrides; :mod:`~sawyer_trace.sweep.variants`). Every variant becomes an
ordinary run folder under the sweep folder, named by a short stable id (a hash of its resolved overrides),
holding ``summary.json`` and ``scenario.toml`` as ``sawyer-trace run`` writes them (recordings off unless
``record``), plus ``variant.json`` (its swept values and outcome, written last: a folder with it is
finished, which ``resume`` relies on). The sweep folder gets ``results.csv`` (one row per variant: ``id``,
the swept keys, the summary metrics flattened to dotted names without the wall-clock keys, then ``ok`` and
``reason``), ``results.parquet`` when pyarrow is importable, ``report.md`` (best and worst variants by a
metric; :mod:`~sawyer_trace.sweep.results`) and ``plots/`` (every metric against every swept key;
:mod:`~sawyer_trace.sweep.plots`).

Engines run the sweep's tasks (:mod:`~sawyer_trace.sweep.tasks`): ``local``, worker processes forked from a
forkserver that imported the simulation once (:mod:`~sawyer_trace.sweep.local`; ``jobs = 1`` runs in this
process), and ``ray``, the same tasks on a cluster or a local Ray instance (:mod:`~sawyer_trace.sweep.ray`).
Variants that differ only in the controller gains share their plan, and those that share a plan are
simulated together, one ``mujoco.rollout`` call over all their models per chunk
(:mod:`~sawyer_trace.sweep.gains`); their results equal the per-variant runs'.

Bad input in a variant (a value out of range, an unreachable waypoint) and a run that diverges are rows
with ``ok = false`` and the one-line reason; the sweep goes on. Interrupted (Ctrl-C), the workers stop, the
finished rows are kept and the results so far written; ``resume`` skips finished variants
(:mod:`~sawyer_trace.sweep.driver`).
"""

from sawyer_trace.sweep.driver import BATCH_MODES, ENGINES, run_sweep, sweep
from sawyer_trace.sweep.results import SweepResults
from sawyer_trace.sweep.runs import Outcome
from sawyer_trace.sweep.variants import (
    GAIN_KEYS,
    Variant,
    make_variants,
    parse_grid,
    parse_random,
    points,
    split_values,
)

__all__ = [
    "BATCH_MODES",
    "ENGINES",
    "GAIN_KEYS",
    "Outcome",
    "SweepResults",
    "Variant",
    "make_variants",
    "parse_grid",
    "parse_random",
    "points",
    "run_sweep",
    "split_values",
    "sweep",
]
