"""MoeadLoop is pymoo's MOEAD on plain arrays: the same offspring, bit for bit, for the same seed.

The reference is pymoo itself, driven by ask/tell exactly as app/engine/reach/moead.py drove it before
(MOEAD with Tchebicheff, SBX(prob=1.0, eta), PM(eta)), on maps whose objectives fold and saturate so
that every branch of the operators is taken (clamping at the bounds, equal parents, equal bounds).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from app.engine.reach.moead_loop import MoeadLoop


def objectives(X: np.ndarray) -> np.ndarray:
    """A bi-objective map with a folded, partly flat front (minimised)."""
    s = np.sin(3.0 * X).sum(axis=1)
    c = np.cos(2.0 * X[:, :1]).ravel() + X.sum(axis=1) ** 2
    return np.column_stack([np.minimum(s, 0.5), -np.abs(c - 1.0)])


def pymoo_run(xl: np.ndarray, xu: np.ndarray, P: int, seed: int, initial: Any, **kw: Any) -> Any:
    from pymoo.algorithms.moo.moead import MOEAD
    from pymoo.core.evaluator import Evaluator
    from pymoo.core.problem import Problem
    from pymoo.decomposition.tchebicheff import Tchebicheff
    from pymoo.operators.crossover.sbx import SBX
    from pymoo.operators.mutation.pm import PM
    from pymoo.operators.sampling.rnd import FloatRandomSampling
    from pymoo.util.ref_dirs import get_reference_directions

    class Toy(Problem):
        def _evaluate(self, X: np.ndarray, out: dict[str, Any], *args: Any, **kwargs: Any) -> None:
            out["F"] = objectives(X)

    problem = Toy(n_var=len(xl), n_obj=2, xl=xl, xu=xu)
    ref = get_reference_directions("uniform", 2, n_partitions=P - 1)
    alg = MOEAD(
        ref,
        n_neighbors=kw["n_neighbors"],
        decomposition=Tchebicheff(),
        prob_neighbor_mating=kw["prob_neighbor_mating"],
        crossover=SBX(prob=1.0, eta=kw["sbx_eta"]),
        mutation=PM(eta=kw["pm_eta"]),
        sampling=FloatRandomSampling() if initial is None else initial,
        seed=seed,
    )
    alg.setup(problem, termination=("n_gen", 10**9))
    return alg, problem, Evaluator(), ref


@pytest.mark.parametrize(
    ("n_var", "P", "seed", "seeded", "flat"),
    [(6, 20, 0, False, False), (2, 7, 3, True, False), (4, 29, 11, True, True), (1, 5, 5, False, False)],
)
def test_the_same_offspring_as_pymoo_bit_for_bit(n_var: int, P: int, seed: int, seeded: bool, flat: bool) -> None:
    from pymoo.core.individual import Individual

    rng = np.random.default_rng(seed + 100)
    xl = -rng.random(n_var) * 2.0
    xu = rng.random(n_var) * 2.0
    if flat:
        xu[0] = xl[0]  # a variable with equal bounds: SBX and PM leave it alone
    initial = None
    if seeded:
        # Box corners and repeats: equal parents (SBX's "too close") and children at the bounds.
        corners = np.where(rng.random((P, n_var)) < 0.5, xl, xu)
        corners[: P // 3] = corners[0]
        initial = corners
    kw = {"n_neighbors": min(20, P), "prob_neighbor_mating": 0.9, "sbx_eta": 20.0, "pm_eta": 20.0}
    alg, problem, evaluator, ref = pymoo_run(xl, xu, P, seed, initial, **kw)
    loop = MoeadLoop(xl, xu, ref, seed=seed, initial_x=initial, **kw)

    for step in range(P * 12 + 1):  # the initial population and 12 generations
        off = alg.ask()
        X_ref = np.atleast_2d(off.X if isinstance(off, Individual) else off.get("X"))
        X = loop.ask()
        assert X.shape == X_ref.shape
        assert np.array_equal(X, X_ref), f"offspring {step} differs"
        evaluator.eval(problem, off)
        alg.tell(infills=off)
        loop.tell(objectives(X))
    assert np.array_equal(loop.X, alg.pop.get("X"))
    assert np.array_equal(loop.F, alg.pop.get("F"))


def test_tell_without_ask_is_refused() -> None:
    loop = MoeadLoop(np.zeros(2), np.ones(2), np.array([[0.0, 1.0], [1.0, 0.0]]), n_neighbors=2,
                     prob_neighbor_mating=0.9, sbx_eta=20, pm_eta=20, seed=0)  # fmt: skip
    with pytest.raises(RuntimeError):
        loop.tell(np.zeros((2, 2)))
