"""Process plumbing the engine needs for its own worker pools (standard library only).

Kept in the engine so that `app.engine.reach.local` can use it without importing the service
(`app.server` imports this too: one definition).
"""

from __future__ import annotations

import os
import signal
import sys


def set_parent_death_signal(sig: int) -> None:
    """Ask Linux to send ``sig`` to this process when its parent dies (no-op elsewhere).

    A pool process (a tube's spawn pool, a Celery worker's children, an embedded worker) must not
    outlive the process that will collect its work: an orphan goes on computing for nobody.
    """
    if sys.platform.startswith("linux"):
        import ctypes

        pr_set_pdeathsig = 1
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(pr_set_pdeathsig, int(sig))


def die_with_parent(parent_pid: int) -> None:
    """SIGKILL this process when its parent dies, and exit now if ``parent_pid`` is already gone.

    The death signal is armed only from here on: a parent that died between the fork and this
    call has made us an orphan already, which ``getppid`` shows.
    """
    set_parent_death_signal(signal.SIGKILL)
    if os.getppid() != parent_pid:
        os._exit(1)
