"""`tubes tube` killed with SIGKILL (a timeout, the OOM killer) leaves no process behind.

Its spawn pool (app/engine/reach/local.py) and multiprocessing's resource tracker must end with
it, as a Celery worker's pool does: an orphan goes on computing for nobody.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from processes import cmdline, descendants, running, signal_all

pytestmark = pytest.mark.timeout(180)


def test_a_killed_tube_command_leaves_no_orphans(tmp_path: Path, ce5: dict[str, Any]) -> None:
    spec = tmp_path / "spec.json"
    # Big enough to keep two pool processes busy for minutes: the kill comes long before the end.
    spec.write_text(json.dumps({**ce5, "job": {"population": 40, "generations": 200, "n": 0}}))
    tubes = str(Path(sys.executable).with_name("tubes"))
    log = (tmp_path / "tube.log").open("wb")
    proc = subprocess.Popen(
        [tubes, "tube", str(spec), "--out", str(tmp_path / "out"), "--altitudes", "5000,3000", "--workers", "2"],
        stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
    )  # fmt: skip
    kids: list[int] = []
    try:
        deadline = time.monotonic() + 120
        while True:
            kids = descendants(proc.pid)
            pool = [p for p in kids if "spawn_main" in cmdline(p)]
            if len(pool) >= 2 and any("resource_tracker" in cmdline(p) for p in kids):
                break
            assert proc.poll() is None, (tmp_path / "tube.log").read_text()
            assert time.monotonic() < deadline, f"no spawn pool after 120 s: {[cmdline(p) for p in kids]}"
            time.sleep(0.2)
        time.sleep(2.0)  # the pool processes are past their start-up and computing
        kids = descendants(proc.pid)
        assert all(running(p) for p in pool)

        os.kill(proc.pid, signal.SIGKILL)  # the parent only: no clean-up code of its runs
        proc.wait(timeout=10)
        deadline = time.monotonic() + 15
        while any(running(p) for p in kids) and time.monotonic() < deadline:
            time.sleep(0.1)
        left = {p: cmdline(p) for p in kids if running(p)}
        assert not left, f"orphans still running 15 s after the kill: {left}"
    finally:
        signal_all([proc.pid, *descendants(proc.pid), *kids], signal.SIGKILL)  # orphans too, if any
        if proc.poll() is None:
            proc.kill()
        log.close()
