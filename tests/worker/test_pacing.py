"""Work paced by time (worker.pacing): same results as one call, pieces of about the target time."""

from __future__ import annotations

import itertools
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

from app.engine.descent_model import FloatArray
from worker.pacing import PacedModel


@pytest.fixture(scope="module")
def case() -> Any:
    from app.engine import load_case

    return load_case("ce5")


def _rows(case: Any, n: int, seed: int) -> FloatArray:
    half = np.array([p.half_width for p in case.uncertainty])
    return np.random.default_rng(seed).uniform(-half, half, size=(n, len(half)))


def test_paced_batch_is_the_batch_of_one_call(case: Any) -> None:
    U = _rows(case, 40, 1)
    alts = [5000.0, 3000.0, case.ground_altitude_m]
    whole = case.simulate_batch(U, alts)
    seen: list[int] = []
    paced = PacedModel(case, seen.append, target_s=0.01, first_rows=4)
    pieces = paced.simulate_batch(U, alts)
    assert paced.pieces > 2, "a 10 ms target on 40 descents must cut the batch"
    assert seen[-1] == 40 and all(b > a for a, b in itertools.pairwise(seen))
    for name in ("east_m", "north_m", "time_s", "v_up_mps"):
        assert np.array_equal(getattr(whole, name), getattr(pieces, name), equal_nan=True), name
    assert np.array_equal(whole.status, pieces.status) and np.array_equal(whole.failed, pieces.failed)
    assert paced.ground_altitude_m == case.ground_altitude_m  # everything else is the case's


def test_montecarlo_through_a_paced_model_is_unchanged(case: Any) -> None:
    from app.engine.montecarlo import run_montecarlo

    plain = run_montecarlo(case, 30, [3000.0], 5)
    paced = PacedModel(case, lambda _: None, target_s=0.005, first_rows=2)
    again = run_montecarlo(paced, 30, [3000.0], 5)
    assert paced.pieces > 3
    assert np.array_equal(plain.east_m, again.east_m, equal_nan=True)
    assert np.array_equal(plain.north_m, again.north_m, equal_nan=True)
    assert plain.landing.stats.cep_m == again.landing.stats.cep_m


@dataclass
class _Clock:
    """A stand-in model whose rows cost ``row_s`` of wall time each: a machine whose load changes."""

    row_s: float
    calls: int = 0

    def simulate_batch(self, U: FloatArray, altitudes_m: Sequence[float]) -> Any:
        self.calls += 1
        time.sleep(self.row_s * len(U))
        return _Rows(np.zeros((len(U), len(altitudes_m))), np.asarray(altitudes_m, dtype=float))


@dataclass(frozen=True)
class _Rows:
    east_m: FloatArray
    altitudes_m: FloatArray


def test_pieces_follow_the_rate_when_the_load_changes() -> None:
    target_s = 0.1
    model = _Clock(row_s=0.002)
    durations: list[float] = []
    last = [time.perf_counter()]

    def after_piece(_: int) -> None:
        now = time.perf_counter()
        durations.append(now - last[0])
        last[0] = now

    paced = PacedModel(model, after_piece, target_s=target_s, first_rows=4)
    out = paced.simulate_batch(np.zeros((400, 3)), [1000.0])
    assert out.east_m.shape == (400, 1) and out.altitudes_m.tolist() == [1000.0]
    quiet = paced.next_piece_rows()
    # 2 ms a row: 50 rows make the 0.1 s target (sleep only ever oversleeps, so at most that).
    assert 25 <= quiet <= 50, quiet
    model.row_s = 0.008  # the machine gets four times as busy
    durations.clear()
    last[0] = time.perf_counter()
    paced.simulate_batch(np.zeros((200, 3)), [1000.0])
    assert paced.next_piece_rows() <= quiet / 2, "the pieces did not shrink when each row got slower"
    # After the first slow piece (still sized for the quiet machine) every piece is near the target.
    assert max(durations[1:]) < 3 * target_s, durations
