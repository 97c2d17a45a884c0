"""Write faults end a run cleanly: one line naming the file and the cause, exit 1, no temporary files.

* a real, nearly full file system (a small tmpfs, where this machine lets us mount one);
* a full disk injected under each writer in turn (run.mcap, video.mp4, plots, plan.npz,
  scenario.toml, summary.json): ``OSError(ENOSPC)`` from the layer below our code (the file object under the
  MCAP writer, PyAV's muxer, matplotlib's output file, the atomic writer's file);
* ``kill -9`` in the middle of a run, then a run into the same folder: it removes the stale
  temporary files (one line saying so) and ends with one complete set of outputs.
"""

from __future__ import annotations

import builtins
import errno
import io
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import matplotlib.pyplot as plt
import pytest
from conftest import REPO, run_cli
from mcap.reader import make_reader

from sawyer_trace import atomic, cli
from sawyer_trace import plan as plan_module
from sawyer_trace.record import forked, mcapio
from sawyer_trace.record.mcap import scheduling
from sawyer_trace.record.video.gl import probe_gl
from sawyer_trace.record.video.h264 import H264Writer

SHORT = ["--quiet", "--set", "source.shape.radius=0.02", "--set", "mapping.approach_height=0.03", "--set",
         "mapping.approach_points=5", "--set", "sim.settle_time=0.1"]
SMALL_VIDEO = ["--set", "output.width=160", "--set", "output.height=120", "--set", "output.fps=10"]
NO_VIDEO = ["--set", "output.video=false"]
LINE = re.compile(r"^sawyer-trace: error: (?P<file>\S+): no space left on device$")


def _gl_reason() -> str | None:
    from sawyer_trace.errors import UserError

    try:
        probe_gl()
    except UserError as error:
        return str(error)
    return None


def _enospc() -> OSError:
    return OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


class Disk:
    """A file system with ``free`` bytes left: writes past that raise ``OSError(ENOSPC)`` (what fits
    is written, as a real full disk does). ``only`` limits it to files whose name contains that text."""

    def __init__(self, free: int, only: str | None = None):
        self.free = free
        self.only = only
        self.failures = 0

    def charge(self, size: int) -> int:
        """Take ``size`` bytes; returns how many fit, counting a failure when not all did."""
        fit = max(0, min(size, self.free))
        self.free -= fit
        if fit < size:
            self.failures += 1
        return fit

    def open(self, file, mode="r", *args, **kwargs):
        handle = builtins.open(file, mode, *args, **kwargs)
        if not any(c in mode for c in "wax") or (self.only and self.only not in os.fspath(file)):
            return handle
        return _Limited(handle, self)


class _Limited:
    def __init__(self, handle, disk: Disk):
        self._handle, self._disk = handle, disk

    def write(self, data):
        fit = self._disk.charge(len(data))
        self._handle.write(data[:fit])
        if fit < len(data):
            raise _enospc()
        return len(data)

    def __getattr__(self, name):
        return getattr(self._handle, name)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self._handle.close()


class _FullMuxer:
    """PyAV's output container on a disk with ``disk.free`` bytes left (packets charged by size,
    the moov atom written on close by 4 kB)."""

    def __init__(self, container, disk: Disk):
        self._container, self._disk = container, disk

    def mux(self, packet):
        if self._disk.charge(packet.size) < packet.size:
            raise _enospc()
        self._container.mux(packet)

    def close(self):
        self._container.close()
        if self._disk.charge(4096) < 4096:
            raise _enospc()

    def __getattr__(self, name):
        return getattr(self._container, name)


def _inject(monkeypatch, where: str, disk: Disk) -> None:
    if where == "run.mcap":
        monkeypatch.setattr(mcapio, "open", disk.open, raising=False)
        # recorded in this process, so that disk.failures counts (test_a_full_disk_in_the_recording_process
        # covers the forked recorder)
        monkeypatch.setattr(forked, "can_fork", lambda: False)
    elif where == "video.mp4":
        original = H264Writer.__init__

        def init(self, *args, **kwargs):
            original(self, *args, **kwargs)
            self._container = _FullMuxer(self._container, disk)

        monkeypatch.setattr(H264Writer, "__init__", init)
    elif where == "plots":
        original_savefig = plt.Figure.savefig

        def savefig(self, fname, **kwargs):
            buffer = io.BytesIO()
            original_savefig(self, buffer, **kwargs)
            with disk.open(fname, "wb") as handle:
                handle.write(buffer.getvalue())

        monkeypatch.setattr(plt.Figure, "savefig", savefig)
    elif where == "plan.npz":
        monkeypatch.setattr(plan_module, "open", disk.open, raising=False)
    else:  # scenario.toml, summary.json: the atomic writer's own file
        disk.only = where
        monkeypatch.setattr(atomic, "open", disk.open, raising=False)


def _leftovers(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.name.endswith(".part")) \
        if folder.exists() else []


@pytest.mark.parametrize("where, free", [("run.mcap", 40_000), ("video.mp4", 5_000), ("plots", 20_000),
                                         ("plan.npz", 2_000), ("scenario.toml", 100), ("summary.json", 100)])
def test_a_full_disk_under_each_writer_is_one_line_and_exit_1(where, free, tmp_path, monkeypatch, capsys):
    extra = NO_VIDEO
    if where == "video.mp4":
        reason = _gl_reason()
        if reason:
            pytest.skip(f"no offscreen OpenGL here: {reason}")
        extra = SMALL_VIDEO
    disk = Disk(free)
    _inject(monkeypatch, where, disk)
    out = tmp_path / "out"
    code = cli.main(["run", "circle", "--out", str(out), *SHORT, *extra])
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert disk.failures >= 1, "the injected disk never filled up: the test did not test anything"
    assert code == 1, captured.err
    assert len(lines) == 1, captured.err
    match = LINE.match(lines[0])
    assert match, lines[0]
    named = Path(match["file"])
    if where == "plots":
        assert named.parent == out / "plots" and named.suffix == ".png"
    else:
        assert named == out / where
    assert not named.exists(), "the file that could not be written is left behind"
    assert _leftovers(out) == []
    assert not (out / "summary.json").exists(), "a summary claims a run whose files are incomplete"
    assert not mcapio._OPEN, "an MCAP writer was left open"
    assert plt.get_fignums() == [], "figures were left open"


def test_a_full_disk_in_the_recording_process_is_one_line_and_exit_1(tmp_path, monkeypatch, capsys):
    """The same fault with run.mcap recorded in its forked process (it inherits the full disk): the child's
    error reaches the loop, the file is removed, the run says so in one line."""
    if not forked.can_fork():
        pytest.skip("no fork here: run.mcap is recorded in the run's process")
    monkeypatch.setattr(scheduling, "PROCESS_MIN_CORES", 1)  # in a process of its own on any machine
    monkeypatch.setattr(mcapio, "open", Disk(40_000).open, raising=False)
    started = []
    start = forked.ForkedRecorder.start
    monkeypatch.setattr(forked.ForkedRecorder, "start", lambda self, context: started.append(1) or start(self, context))
    out = tmp_path / "out"
    code = cli.main(["run", "circle", "--out", str(out), *SHORT, *NO_VIDEO])
    lines = capsys.readouterr().err.splitlines()
    assert started == [1], "run.mcap was not recorded in a process of its own"
    assert code == 1 and lines == [f"sawyer-trace: error: {out / 'run.mcap'}: no space left on device"], lines
    assert not (out / "run.mcap").exists() and not (out / "summary.json").exists()
    assert _leftovers(out) == []


def test_a_full_disk_is_reported_in_a_fresh_interpreter_without_a_panic_at_exit(tmp_path):
    """The same injected fault as above for run.mcap, in a process of its own: what it prints up
    to the interpreter's exit (where an unclosed SDK writer made pyo3 panic) is one line."""
    out = tmp_path / "out"
    script = (
        "import builtins, errno, os, sys\n"
        "from sawyer_trace import cli\n"
        "from sawyer_trace.record import mcapio\n"
        "left = [30_000]\n"
        "class Full:\n"
        "    def __init__(self, handle): self.handle = handle\n"
        "    def write(self, data):\n"
        "        fit = max(0, min(len(data), left[0])); left[0] -= fit; self.handle.write(data[:fit])\n"
        "        if fit < len(data): raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))\n"
        "        return len(data)\n"
        "    def __getattr__(self, name): return getattr(self.handle, name)\n"
        "mcapio.open = lambda *a, **k: Full(builtins.open(*a, **k))\n"
        f"sys.exit(cli.main(['run', 'circle', '--out', {str(out)!r}, *{SHORT + NO_VIDEO!r}]))\n"
    )
    env = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300, env=env)
    assert result.returncode == 1, result.stderr
    assert result.stderr.splitlines() == [f"sawyer-trace: error: {out / 'run.mcap'}: no space left on device"], \
        result.stderr
    assert _leftovers(out) == []


@pytest.fixture
def small_tmpfs(tmp_path):
    """A 64 KiB tmpfs (mounting needs root and a kernel that allows it; skipped otherwise)."""
    if sys.platform != "linux" or os.geteuid() != 0 or not shutil.which("mount"):
        pytest.skip("mounting a tmpfs needs root on Linux")
    point = tmp_path / "small"
    point.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(point)], capture_output=True,
                          text=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {' '.join(done.stderr.split()) or done.returncode}")
    try:
        yield point
    finally:
        subprocess.run(["umount", str(point)], capture_output=True)


def test_a_real_full_file_system_gives_one_line_exit_1_and_no_panic(small_tmpfs):
    out = small_tmpfs / "x"
    result = run_cli("run", "circle", "--out", str(out), *SHORT, *NO_VIDEO, timeout=300)
    lines = result.stderr.splitlines()
    assert result.returncode == 1, result.stderr
    assert lines == [f"sawyer-trace: error: {out / 'run.mcap'}: no space left on device"], result.stderr
    assert _leftovers(out) == []
    assert not (out / "run.mcap").exists() and not (out / "summary.json").exists()


def _wait_gone(pid: int, timeout: float = 20.0) -> bool:
    """Whether process ``pid`` has ended (waiting up to ``timeout`` s)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.05)
    return False


def _temporaries(folder: Path) -> list[Path]:
    return sorted(folder.glob(f".*{atomic.TEMP_MARK}*{atomic.TEMP_SUFFIX}")) if folder.exists() else []


def test_kill_9_mid_run_then_a_rerun_cleans_up_and_completes(tmp_path):
    out = tmp_path / "run"
    args = [sys.executable, "-m", "sawyer_trace.cli", "run", "circle", "--out", str(out), "--quiet",
            *NO_VIDEO, "--set", "output.plots=false", "--set",
            "sim.settle_time=500"]  # ~10 s of wall time at 50x real time
    env = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    process = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and process.poll() is None and not _temporaries(out):
            time.sleep(0.02)
        assert process.poll() is None, f"the run ended before it could be killed: {process.stderr.read()}"
        # a few chunks into the file: it has bytes in it (on a loaded machine that takes longer than on an idle
        # one, so wait for them rather than for a fixed time), then half a second more
        while time.monotonic() < deadline and process.poll() is None and not any(
                p.stat().st_size > 0 for p in _temporaries(out) if p.exists()):
            time.sleep(0.02)
        time.sleep(0.5)
        assert process.poll() is None, f"the run ended before it could be killed: {process.stderr.read()}"
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
        process.stderr.close()
    stale = _temporaries(out)
    assert [p.name.split(atomic.TEMP_MARK)[0] for p in stale] == [".run.mcap"], stale
    # written by the run's process or by its recording process, which leaves it too when the run is killed
    writer = int(re.search(re.escape(atomic.TEMP_MARK) + r"(\d+)-", stale[0].name)[1])
    assert writer == process.pid or _wait_gone(writer), stale[0].name
    assert stale[0].stat().st_size > 0  # it had written into it
    result = run_cli("run", "circle", "--out", str(out), *SHORT, *NO_VIDEO, timeout=300)
    assert result.returncode == 0, result.stderr
    notes = [line for line in result.stderr.splitlines() if "temporary file" in line]
    assert len(notes) == 1 and "removed 1 temporary file" in notes[0] and stale[0].name in notes[0], result.stderr
    assert _temporaries(out) == [] and _leftovers(out) == []
    assert sorted(p.name for p in out.iterdir()) == ["layout.json", "plan.npz", "plots", "run.mcap", "scenario.toml",
                                                     "summary.json"]
    with open(out / "run.mcap", "rb") as handle:
        summary = make_reader(handle).get_summary()
    assert summary.statistics.message_count > 0


def test_stale_temporaries_are_only_those_of_processes_that_are_gone(tmp_path):
    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True, check=True)
    dead_pid = int(gone.stdout)
    dead = tmp_path / f".run.mcap{atomic.TEMP_MARK}{dead_pid}-abc123.part"
    alive = tmp_path / f".summary.json{atomic.TEMP_MARK}{os.getpid()}-def456.part"
    foreign = tmp_path / ".notes.txt.part"  # not ours: never touched
    for path in (dead, alive, foreign):
        path.write_bytes(b"x")
    try:
        os.kill(dead_pid, 0)
        pytest.skip(f"pid {dead_pid} was reused already")
    except ProcessLookupError:
        pass
    assert atomic.remove_stale_temporaries(tmp_path) == [dead]
    assert not dead.exists() and alive.exists() and foreign.exists()
