"""What machine a benchmark ran on: shared by the scripts in bench/ (run as `python bench/NAME.py`)."""

from __future__ import annotations

import platform


def cpu_model() -> str:
    """The processor's model name as /proc/cpuinfo gives it."""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"
