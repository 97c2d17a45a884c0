"""A reader that goes away early (`sawyer-trace keys | head -1`) gets no traceback from the command."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path


def test_a_closed_pipe_is_no_traceback():
    script = Path(sys.executable).with_name("sawyer-trace")
    command = [str(script)] if script.is_file() else [sys.executable, "-m", "sawyer_trace.cli"]
    process = subprocess.Popen([*command, "keys"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    process.stdout.close()  # the reader is gone before the command writes: its writes meet a broken pipe
    stderr = process.stderr.read().decode()
    process.wait(timeout=120)
    assert "Traceback" not in stderr and "BrokenPipe" not in stderr, stderr
    assert process.returncode == 1
