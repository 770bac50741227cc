"""Work paced by time: a descent model whose batches run in pieces of about one second each.

A worker notices a cancel, and writes its progress and heartbeat, between two calls into the
engine: a compiled batch holds the GIL until it returns, so even the heartbeat thread waits for
it. Batches sized by row count (``n / 20``, at most 2,000 rows) took seconds on a quiet machine
and tens of seconds at a load of 10 (the rate per process falls with the share of a core it gets),
so a cancel went unnoticed and a heartbeat went stale for that long. :class:`PacedModel` cuts every
``simulate_batch`` into pieces sized from the rate it measures on the previous pieces, about
``target_s`` of work each whatever the load, and calls back after each piece.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from app.engine.descent_model import FloatArray

#: Rows of the first piece, before any rate is known: a few per numba thread, so the first
#: measurement is not the thread pool's wake-up alone, and small enough to return within a second
#: even on a loaded machine (CE-5 descents take about 1 to 10 ms of one core each).
FIRST_PIECE_ROWS = 16
#: A piece at most this many times the previous one: a rate measured on a piece that happened to
#: run fast (short descents, a quiet moment) must not make the next piece take minutes.
MAX_GROWTH = 4.0


class PacedModel:
    """A descent model (``app.engine.descent_model.DescentModel``) around another, paced by time.

    Every attribute but ``simulate_batch`` is the wrapped model's. ``simulate_batch`` runs its rows
    in consecutive pieces and returns the same result as one call (rows are independent descents;
    each piece is concatenated in order). After each piece ``after_piece(rows_done)`` is called with
    the rows simulated by this model so far, over every call: the place to report progress, beat
    the heartbeat, and raise to stop (a cancel).

    Parameters
    ----------
    model : DescentModel
        The model simulated (an ``app.engine.Case``).
    after_piece : callable
        ``after_piece(rows_done)``; may raise, which stops the batch.
    target_s : float
        Wall-clock seconds of work per piece.
    min_rows : int
        Fewest rows per piece (the threads need a few each to stay busy).
    """

    def __init__(
        self,
        model: Any,
        after_piece: Callable[[int], None],
        *,
        target_s: float = 1.0,
        min_rows: int = 4,
        first_rows: int = FIRST_PIECE_ROWS,
    ) -> None:
        self._model = model
        self._after_piece = after_piece
        self.target_s = target_s
        self.min_rows = max(1, min_rows)
        self.rows_done = 0
        self.pieces = 0
        self.rate_rows_per_s: float | None = None
        self._next_rows = max(self.min_rows, first_rows)

    def __getattr__(self, name: str) -> Any:
        # Only called for what this class lacks: the wrapped model answers everything else.
        return getattr(self._model, name)

    def next_piece_rows(self) -> int:
        """Rows of the next piece: about ``target_s`` at the measured rate."""
        return self._next_rows

    def _measured(self, rows: int, elapsed_s: float) -> None:
        rate = rows / max(elapsed_s, 1e-6)
        # Slower at once (the load rose: the next piece must not overrun), faster by halves (one
        # piece that happened to run quickly does not double the next).
        old = self.rate_rows_per_s
        self.rate_rows_per_s = rate if old is None or rate < old else 0.5 * (old + rate)
        wanted = self.rate_rows_per_s * self.target_s
        self._next_rows = max(self.min_rows, min(math.floor(wanted), math.ceil(MAX_GROWTH * rows)))

    def simulate_batch(self, U: FloatArray, altitudes_m: Sequence[float]) -> Any:
        """The wrapped model's ``simulate_batch`` of all rows of ``U``, run in timed pieces."""
        rows = np.asarray(U, dtype=np.float64)
        results = []
        start = 0
        while start < len(rows) or not results:
            piece = rows[start : start + self._next_rows]
            t0 = time.perf_counter()
            results.append(self._model.simulate_batch(piece, altitudes_m))
            self._measured(len(piece), time.perf_counter() - t0)
            start += len(piece)
            self.rows_done += len(piece)
            self.pieces += 1
            self._after_piece(self.rows_done)
        return results[0] if len(results) == 1 else concatenate(results)


def paced(model: Any, after_piece: Callable[[int], None], target_s: float) -> Any:
    """``model`` paced by time (:class:`PacedModel`), or ``model`` itself when ``target_s`` is 0."""
    return PacedModel(model, after_piece, target_s=target_s) if target_s > 0 else model


def concatenate(results: Sequence[Any]) -> Any:
    """One batch result from consecutive pieces: every per-row array joined along rows.

    The altitudes are the same in every piece and kept once; every other field of the
    ``app.engine.BatchResult`` dataclass has one row per descent.
    """
    first = results[0]
    joined = {
        f.name: np.concatenate([getattr(r, f.name) for r in results], axis=0)
        for f in dataclasses.fields(first)
        if f.name != "altitudes_m"
    }
    return dataclasses.replace(first, **joined)
