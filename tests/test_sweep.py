"""Sweeps: variants as ordinary run folders, equal to separate runs whatever the engine, jobs or batching;
failures are rows; Ctrl-C keeps the finished rows and --resume completes; the Ray engine agrees."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from sawyer_trace import cli
from sawyer_trace.cores import Parallelism
from sawyer_trace.errors import UserError
from sawyer_trace.summary import flatten, is_wall_clock
from sawyer_trace.sweep import points, split_values, sweep

GRID = ["--grid", "control.natural_frequency=20,30", "--grid", "trajectory.trace_speed=0.081,0.1"]
OFF = ["--set", "output.mcap=false", "--set", "output.video=false", "--set", "output.plots=false"]


def _rows(path: Path) -> list[dict]:
    with open(path, newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


def _physics(summary: dict) -> dict:
    """The summary without its wall-clock keys."""
    return flatten(summary, wall_clock=False)


def _sweep(out: Path, *args: str) -> None:
    assert cli.main(["sweep", "circle", *args, "--quiet", "--out", str(out)]) == 0


@pytest.fixture(scope="module")
def grid_runs(tmp_path_factory) -> dict:
    """The 2x2 grid two ways (2 workers, batching the gain variants; in this process, one run per variant)
    and the four separate ``run`` calls it must equal. (The pool without batching: the interrupt test.)"""
    base = tmp_path_factory.mktemp("grid")
    _sweep(base / "pool-batched", *GRID, "--jobs", "2")
    _sweep(base / "serial", *GRID, "--jobs", "1", "--batch", "off")
    runs = {}
    for w in ("20", "30"):
        for v in ("0.081", "0.1"):
            out = base / f"run-{w}-{v}"
            assert cli.main(["run", "circle", *OFF, "--set", f"control.natural_frequency={w}",
                             "--set", f"trajectory.trace_speed={v}", "--quiet", "--out", str(out)]) == 0
            runs[(w, v)] = out
    return {"base": base, "runs": runs}


@pytest.mark.parametrize("name", ["pool-batched", "serial"])
def test_grid_equals_separate_runs(grid_runs, name):
    folder = grid_runs["base"] / name
    rows = _rows(folder / "results.csv")
    assert len(rows) == 4
    assert sorted(p.name for p in folder.iterdir() if (p / "variant.json").exists()) == sorted(r["id"] for r in rows)
    assert list(rows[0])[:3] == ["id", "control.natural_frequency", "trajectory.trace_speed"]
    assert list(rows[0])[-2:] == ["ok", "reason"]
    for row in rows:
        run = grid_runs["runs"][(row["control.natural_frequency"], row["trajectory.trace_speed"])]
        variant = folder / row["id"]
        assert row["ok"] == "true" and row["reason"] == ""
        expected = json.loads((run / "summary.json").read_text())
        assert _physics(json.loads((variant / "summary.json").read_text())) == _physics(expected)
        assert (variant / "scenario.toml").read_bytes() == (run / "scenario.toml").read_bytes()
        for key, value in _physics(expected).items():  # the CSV carries every digit
            if isinstance(value, float):
                assert float(row[key]) == value, key
        assert not any(is_wall_clock(k) for k in row)
        assert not (variant / "run.mcap").exists()


def test_engines_and_jobs_write_the_same_results(grid_runs):
    base = grid_runs["base"]
    reference = (base / "serial" / "results.csv").read_bytes()
    assert (base / "pool-batched" / "results.csv").read_bytes() == reference
    walls = [json.loads((base / "pool-batched" / r["id"] / "summary.json").read_text())["sim"]["wall_s"]
             for r in _rows(base / "pool-batched" / "results.csv")]
    assert len(set(walls)) == 2  # two batches (one per trace speed), each member gets the batch's share


def test_report_ranks_by_the_metric_and_plots_every_key(grid_runs):
    folder = grid_runs["base"] / "serial"
    rows = _rows(folder / "results.csv")
    best = min(rows, key=lambda r: float(r["trace.rms_mm"]))
    report = (folder / "report.md").read_text()
    first_table_row = report.split("## Best 4")[1].split("\n")[4]
    assert first_table_row.startswith(f"| {best['id']} |")
    assert sorted(p.name for p in (folder / "plots").iterdir()) == \
        ["control.natural_frequency.png", "trajectory.trace_speed.png"]
    assert (folder / "plots" / "trajectory.trace_speed.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    pq = pytest.importorskip("pyarrow.parquet")
    table = pq.read_table(folder / "results.parquet").to_pylist()
    assert [r["trace.rms_mm"] for r in table] == [float(r["trace.rms_mm"]) for r in rows]


def test_divergence_is_a_row(tmp_path):
    out = tmp_path / "sweep"
    coarse = ["--set", "sim.timestep=0.01", "--set", "sim.chunk_steps=100"]  # 2000 rad/s diverges in chunk 1 of 6
    _sweep(out, *coarse, "--grid", "control.natural_frequency=20,2000", "--jobs", "1")
    rows = {r["control.natural_frequency"]: r for r in _rows(out / "results.csv")}
    assert rows["20"]["ok"] == "true" and float(rows["20"]["trace.rms_mm"]) > 0
    assert rows["2000"]["ok"] == "false" and "mjWARN_BADQACC" in rows["2000"]["reason"]
    # simulated in one batch: the diverged variant left it, the good one went on; each says what a single run says
    for gain, status in (("2000", 1), ("20", 0)):
        single = tmp_path / f"single-{gain}"
        assert cli.main(["run", "circle", *OFF, *coarse, "--set", f"control.natural_frequency={gain}",
                         "--quiet", "--out", str(single)]) == status
        expected = json.loads((single / "summary.json").read_text())
        assert _physics(json.loads((out / rows[gain]["id"] / "summary.json").read_text())) == _physics(expected)
        assert rows[gain]["reason"] == expected["reason"]
    assert "2000" in (out / "report.md").read_text().split("## Failed")[1]


@pytest.mark.parametrize("grid, named", [
    ("control.natural_frequency=20,fast", "control.natural_frequency=fast: control.natural_frequency: expected a "
                                          "number, got 'fast'"),
    ("nosuch.key=1,2", "nosuch.key=1: nosuch: unknown key"),
    ("control.damping_ratio=1,-1", "control.damping_ratio=-1"),
])
def test_a_bad_variant_stops_the_sweep_before_any_runs(tmp_path, capsys, grid, named):
    out = tmp_path / "sweep"
    assert cli.main(["sweep", "circle", "--grid", grid, "--jobs", "1", "--quiet", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert named in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()  # nothing ran, nothing written
    with pytest.raises(UserError, match="variant"):
        sweep("circle", {grid.split("=")[0]: grid.split("=")[1].split(",")}, jobs=1)


def test_a_sweep_whose_every_variant_failed_exits_1(tmp_path, capsys):
    out = tmp_path / "sweep"
    coarse = ["--set", "sim.timestep=0.01", "--set", "sim.chunk_steps=100"]  # both gains diverge in chunk 1
    assert cli.main(["sweep", "circle", *coarse, "--grid", "control.natural_frequency=2000,3000", "--jobs", "1",
                     "--quiet", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "every variant failed (2 of 2" in err and "Traceback" not in err
    rows = _rows(out / "results.csv")
    assert [r["ok"] for r in rows] == ["false", "false"]


def test_interrupt_keeps_finished_rows_and_resume_completes(tmp_path):
    out = tmp_path / "sweep"
    # a short TMPDIR of its own: the forkserver's socket lives in it, and AF_UNIX paths end at 107 bytes
    tmp = Path(tempfile.mkdtemp(prefix="st-sweep-", dir="/tmp"))
    speeds = "0.03,0.031,0.032,0.033"
    args = ["sweep", "circle", "--grid", f"trajectory.trace_speed={speeds}", "--jobs", "2", "--batch", "off",
            "--quiet", "--out", str(out)]
    script = Path(sys.executable).with_name("sawyer-trace")
    env = {**os.environ, "TMPDIR": str(tmp)}
    process = subprocess.Popen([str(script), *args], start_new_session=True, env=env,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not list(out.glob("*/variant.json")) and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    os.killpg(process.pid, signal.SIGINT)  # Ctrl-C in a terminal: the whole process group
    try:
        _, err = process.communicate(timeout=120)
    except subprocess.TimeoutExpired:  # leave nothing running behind a failed test
        os.killpg(process.pid, signal.SIGKILL)
        process.communicate()
        raise
    assert process.returncode == 130, err
    assert "Traceback" not in err
    finished = {p.parent.name for p in out.glob("*/variant.json")}
    rows = _rows(out / "results.csv")
    assert 1 <= len(rows) < 4 and {r["id"] for r in rows} == finished
    assert all(r["ok"] == "true" for r in rows)
    assert not [p for p in out.rglob("*") if p.name.endswith(".part")]
    assert not list(tmp.iterdir())  # the workers' temporary run folders are gone
    tmp.rmdir()
    stamps = {vid: (out / vid / "summary.json").stat().st_mtime_ns for vid in finished}
    _sweep(out, "--grid", f"trajectory.trace_speed={speeds}", "--jobs", "1", "--resume")
    rows = _rows(out / "results.csv")
    assert [r["trajectory.trace_speed"] for r in rows] == speeds.split(",")
    assert all(r["ok"] == "true" for r in rows)
    assert {vid: (out / vid / "summary.json").stat().st_mtime_ns for vid in finished} == stamps  # skipped


def test_python_api_rows_and_frame(grid_runs):
    import sawyer_trace.sweep

    assert sawyer_trace.sweep.sweep is sweep  # the package is a package; the function is its sweep
    rows = sweep("circle", grid={"control.natural_frequency": [20.0, 30.0]},
                 set={"trajectory.trace_speed": 0.081}, jobs=1)
    assert rows.out_dir is None
    csv_rows = {r["control.natural_frequency"]: r for r in _rows(grid_runs["base"] / "serial" / "results.csv")
                if r["trajectory.trace_speed"] == "0.081"}
    assert [r["control.natural_frequency"] for r in rows] == [20.0, 30.0]
    for row, key in zip(rows, ("20", "30")):
        assert row["ok"] is True
        assert row["trace.rms_mm"] == float(csv_rows[key]["trace.rms_mm"])
        assert row["tracking.max_mm"] == float(csv_rows[key]["tracking.max_mm"])
    pd = pytest.importorskip("pandas")
    frame = rows.frame()
    assert isinstance(frame, pd.DataFrame) and list(frame["trace.rms_mm"]) == [r["trace.rms_mm"] for r in rows]


def test_values_points_and_ids():
    assert split_values("[0.6, 0, 0.2],[0.5,0,0.2], 'a,b'") == ["[0.6, 0, 0.2]", "[0.5,0,0.2]", "'a,b'"]
    grid = points({"a": ["1", "2"], "b": ["x", "y", "z"]})
    assert grid == [{"a": a, "b": b} for a in ("1", "2") for b in ("x", "y", "z")]
    drawn = points({}, {"control.damping_ratio": (0.5, 1.5)}, samples=5, seed=3)
    assert len(drawn) == 5 and all(0.5 <= float(p["control.damping_ratio"]) <= 1.5 for p in drawn)
    assert drawn == points({}, {"control.damping_ratio": (0.5, 1.5)}, samples=5, seed=3)
    assert drawn != points({}, {"control.damping_ratio": (0.5, 1.5)}, samples=5, seed=4)
    with pytest.raises(UserError, match="--samples"):
        points({}, {"control.damping_ratio": (0.5, 1.5)})


def test_same_resolved_value_is_the_same_variant(tmp_path):
    with pytest.raises(UserError, match="same scenario"):
        sweep("circle", grid={"control.natural_frequency": [20, 20.0]}, jobs=1)


@pytest.mark.parametrize("args, message", [
    (["--grid", "control.natural_frequency"], "expected KEY=V1,V2"),
    (["--grid", "control.natural_frequency=20", "--set", "control.damping_ratio=-1"], "control.damping_ratio"),
    (["--random", "control.damping_ratio=1:x", "--samples", "2"], "expected KEY=LO:HI"),
    ([], "nothing to sweep"),
])
def test_bad_sweep_input_is_one_line(tmp_path, capsys, args, message):
    assert cli.main(["sweep", "circle", *args, "--out", str(tmp_path / "s"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "s").exists()


def test_ray_engine_on_a_local_instance_writes_the_same_results(grid_runs, tmp_path):
    pytest.importorskip("ray")
    out = tmp_path / "ray"
    _sweep(out, *GRID, "--engine", "ray", "--jobs", "2")
    assert (out / "results.csv").read_bytes() == (grid_runs["base"] / "serial" / "results.csv").read_bytes()
    for row in _rows(out / "results.csv"):
        assert (out / row["id"] / "scenario.toml").read_bytes() == \
            (grid_runs["base"] / "serial" / row["id"] / "scenario.toml").read_bytes()


class _Threads:
    """A subscriber that notes the live threads' names at every chunk."""

    def __init__(self):
        self.names: set[str] = set()

    def on_start(self, context): ...

    def on_chunk(self, chunk):
        import threading

        self.names |= {t.name for t in threading.enumerate()}

    def on_event(self, event): ...

    def on_finish(self, outcome): ...


def test_worker_runs_have_no_second_thread_and_change_nothing(tmp_path):
    from sawyer_trace.runner import run_scenario
    from sawyer_trace.scenario import load_scenario
    from sawyer_trace.sweep.runs import WORKER_PARALLELISM

    loaded = load_scenario("circle", [o for o in OFF if o != "--set"])
    summaries, threads = [], []
    for parallel in (Parallelism(), WORKER_PARALLELISM):
        spy = _Threads()
        summaries.append(run_scenario(loaded, tmp_path / str(parallel.pipeline), progress=False,
                                      extra_subscribers=[spy], parallel=parallel).summary)
        threads.append(any(name.startswith("sawyer-trace-sim") for name in spy.names))
    assert threads == [True, False]
    assert _physics(summaries[0]) == _physics(summaries[1])


def _long_folder(base: Path) -> Path:
    folder = base / ("t" * 60) / ("u" * 60)  # a socket path in it is longer than AF_UNIX's 107 bytes
    folder.mkdir(parents=True)
    return folder


def test_a_long_tmpdir_still_starts_the_forkserver(tmp_path):
    # before: `OSError: AF_UNIX path too long` from the forkserver; now its socket goes to a short folder
    code = ("import time\nfrom sawyer_trace.sweep.local import pool_context\nctx = pool_context()\n"
            "p = ctx.Process(target=time.sleep, args=(0,))\np.start()\np.join()\n"
            "print(ctx.get_start_method(), p.exitcode)")
    env = {**os.environ, "TMPDIR": str(_long_folder(tmp_path))}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["forkserver", "0"]


def test_a_long_tmpdir_without_a_short_folder_is_one_line(tmp_path, capsys, monkeypatch):
    from sawyer_trace.sweep import local

    monkeypatch.setattr(tempfile, "tempdir", str(_long_folder(tmp_path)))
    monkeypatch.setattr(local, "SHORT_FOLDERS", ())
    out = tmp_path / "s"
    assert cli.main(["sweep", "circle", "--grid", "control.natural_frequency=20,30", "--jobs", "2", "--quiet",
                     "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "TMPDIR" in err and "Traceback" not in err
    assert not out.exists()  # refused before anything was written
    # a short one is used where there is one; a TMPDIR short enough is used as it is
    short = tempfile.mkdtemp(prefix="st-", dir="/tmp")  # tmp_path itself may be too long (under xdist)
    try:
        assert len(short) + local.SOCKET_NAME_LENGTH <= local.SOCKET_PATH_MAX
        assert local.socket_folder(str(tmp_path / ("v" * 120)), (str(tmp_path / "missing"), short)) == short
        assert local.socket_folder(short) is None
    finally:
        os.rmdir(short)
