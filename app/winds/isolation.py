"""Run a reader in a child process, so that a C library crashing on a corrupt file cannot take the caller down.

ecCodes (under cfgrib) aborts the whole process on some damaged GRIB files ("double free detected"
in the fuzz test of tests/winds); HDF5 has had such bugs too. The API must answer such an upload with a
422, not lose its worker, so grid uploads are read in a fresh spawned process: a crash, a hang past
the time limit, or any exception comes back as a `WindImportError` naming the file.
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable
from multiprocessing.connection import Connection
from typing import Any

from app.winds.errors import WindImportError

TIME_LIMIT_S = 120.0


def _child(conn: Connection, fn: Callable[..., Any], args: tuple[Any, ...]) -> None:
    try:
        conn.send((True, fn(*args)))
    except WindImportError as exc:
        conn.send((False, (exc.source, exc.where, exc.message)))
    except Exception as exc:  # the child reports everything; the parent decides what it means
        conn.send((False, (None, "file", f"cannot be read ({type(exc).__name__}: {exc})")))
    finally:
        conn.close()


def run_isolated(fn: Callable[..., Any], args: tuple[Any, ...], source: str, time_limit_s: float = TIME_LIMIT_S) -> Any:
    """``fn(*args)`` in a spawned process; its result, or WindImportError(source, ...) if it failed or died."""
    ctx = mp.get_context("spawn")
    receive, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(send, fn, args), daemon=True)
    proc.start()
    send.close()
    try:
        if not receive.poll(time_limit_s):
            raise WindImportError(source, "file", f"reading it took longer than {time_limit_s:g} s")
        ok, value = receive.recv()
    except EOFError:
        proc.join(5.0)
        raise WindImportError(
            source, "file", f"the reading library crashed on it (exit code {proc.exitcode}): the file is corrupt"
        ) from None
    finally:
        receive.close()
        if proc.is_alive():
            proc.kill()
        proc.join(5.0)
    if ok:
        return value
    where_source, where, message = value
    raise WindImportError(where_source or source, where, message)
