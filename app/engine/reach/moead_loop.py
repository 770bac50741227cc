"""MOEA/D as pymoo's ``MOEAD`` runs it, offspring by offspring, without its per-offspring objects.

pymoo's MOEA/D is loop-wise: for every member of the population in a random order it selects two
parents among the neighbours, applies SBX and polynomial mutation, evaluates the one child and
replaces the neighbours it improves in the Tchebycheff sense. Each of those steps goes through
pymoo's Population, Individual and operator machinery, about 0.9 ms of Python per offspring on this
machine: a third of the paper-settings tube once the engine got faster (BENCHMARKS.md).

:class:`MoeadLoop` is the same algorithm on plain arrays. It draws the same random numbers from the
same ``numpy.random.Generator``, in the same order and with the same shapes, and does the same
arithmetic, so that a run with a given seed gives bit for bit the offspring pymoo 0.6 gives
(tests/engine/test_moead_loop.py checks offspring by offspring against pymoo itself). What is kept
of pymoo 0.6.x, for the settings this package uses (SBX with prob 1, prob_var 0.5, prob_exch 1,
prob_bin 0.5; PM with prob 0.9, prob_var min(0.5, 1/n), no at-least-once; Tchebycheff with eps 0;
no repair, no duplicate elimination):

- a generation starts with ``permutation(P)``;
- selection: ``random() < prob_neighbor_mating`` then ``choice(neighbours, 2, replace=False)``,
  else ``permutation(P)[:2]``;
- SBX: ``random(1)`` (crossover or not), ``random((1, 1))`` (exchange), ``random((1, n))`` (which
  variables), ``random(c)`` (spread, c crossed variables), ``random(c)`` (which child gets which);
- PM on both children: ``random((2, n))`` (which variables), ``random(m)`` (m mutated values),
  then ``random(2)`` (which children are mutated at all);
- pymoo keeps the first child and draws ``choice`` over the population of one it returns.

Pure numpy; no pymoo import at run time except for the reference directions.
"""

from __future__ import annotations

from collections.abc import Generator

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.distance import cdist

FloatArray = NDArray[np.float64]

#: Operator constants of pymoo's SBX(prob=1.0, eta) and PM(eta) as this package builds them.
SBX_PROB = 1.0
SBX_PROB_VAR = 0.5
SBX_PROB_BIN = 0.5
SBX_EPS = 1.0e-14
PM_PROB = 0.9


def _clamp(x: FloatArray, xl: FloatArray, xu: FloatArray) -> FloatArray:
    out = np.where(x < xl, xl, x)
    return np.where(out > xu, xu, out)


class MoeadLoop:
    """One MOEA/D run driven by ask/tell: the initial population, then one offspring per ask.

    Parameters
    ----------
    xl, xu : arrays (n_var,)
        Box of the decision variables.
    ref_dirs : array (P, 2)
        Weight vectors (pymoo's "uniform" reference directions); P is the population size.
    n_neighbors, prob_neighbor_mating, sbx_eta, pm_eta, seed
        As pymoo's ``MOEAD(ref_dirs, n_neighbors, Tchebicheff(), prob_neighbor_mating, SBX(prob=1.0,
        eta=sbx_eta), PM(eta=pm_eta), seed=seed)``.
    initial_x : array (P, n_var), optional
        The initial population (pymoo's ``sampling=X``); default uniform random in the box, drawn
        as pymoo's ``FloatRandomSampling`` draws it.
    """

    def __init__(
        self,
        xl: FloatArray,
        xu: FloatArray,
        ref_dirs: FloatArray,
        *,
        n_neighbors: int,
        prob_neighbor_mating: float,
        sbx_eta: float,
        pm_eta: float,
        seed: int,
        initial_x: FloatArray | None = None,
    ) -> None:
        self.xl = np.asarray(xl, dtype=np.float64)
        self.xu = np.asarray(xu, dtype=np.float64)
        self.ref_dirs = np.asarray(ref_dirs, dtype=np.float64)
        self.n_var = len(self.xl)
        self.pop_size = len(self.ref_dirs)
        self.neighbors = np.argsort(cdist(self.ref_dirs, self.ref_dirs), axis=1, kind="quicksort")[:, :n_neighbors]
        self.prob_neighbor_mating = float(prob_neighbor_mating)
        self.sbx_eta = float(sbx_eta)
        self.pm_eta = float(pm_eta)
        self.pm_prob_var = min(0.5, 1.0 / self.n_var)
        self.rng = np.random.default_rng(seed)
        self._initial_x = None if initial_x is None else np.atleast_2d(np.asarray(initial_x, dtype=np.float64))
        self.X: FloatArray = np.empty((0, self.n_var))
        self.F: FloatArray = np.empty((0, 2))
        self.ideal: FloatArray = np.empty(2)
        self._loop: Generator[FloatArray, FloatArray, None] | None = None
        self._pending: FloatArray | None = None

    # ------------------------------------------------------------------ ask / tell

    def ask(self) -> FloatArray:
        """Decision vectors to evaluate next: the whole initial population first, then one offspring."""
        if self._pending is not None:
            return self._pending
        if self._loop is None and not len(self.X):
            if self._initial_x is not None:
                X = self._initial_x.copy()
            else:
                X = self.rng.random((self.pop_size, self.n_var))
                X = self.xl + (self.xu - self.xl) * X
            self._pending = X
            return X
        if self._loop is None:
            self._loop = self._offspring()
        child = next(self._loop)
        self._pending = child
        return child

    def tell(self, F: FloatArray) -> None:
        """Objective values (minimised) of what :meth:`ask` returned, in its order."""
        if self._pending is None:
            raise RuntimeError("tell() without ask()")
        F = np.atleast_2d(np.asarray(F, dtype=np.float64))
        if not len(self.X):
            self.X, self.F = self._pending.copy(), F.copy()
            self.ideal = np.min(self.F, axis=0)
            self._pending = None
            return
        assert self._loop is not None
        self._pending = self._loop.send(F[0])

    # ------------------------------------------------------------------ one generation after another

    def _offspring(self) -> Generator[FloatArray, FloatArray, None]:
        while True:
            for k in self.rng.permutation(self.pop_size):
                child = self._mate(int(k))
                f = yield child[None, :]
                self.ideal = np.min(np.vstack([self.ideal, f]), axis=0)
                self._replace(int(k), child, f)

    def _mate(self, k: int) -> FloatArray:
        rng = self.rng
        if rng.random() < self.prob_neighbor_mating:
            parents = rng.choice(self.neighbors[k], 2, replace=False)
        else:
            parents = rng.permutation(self.pop_size)[:2]
        children = self._pm(self._sbx(self.X[parents]))
        # pymoo keeps the first child, then picks "one of" that population of one.
        rng.choice(np.empty(1, dtype=object))
        return children[0]

    def _sbx(self, X: FloatArray) -> FloatArray:
        """SBX of the two parents X (2, n_var): both children, (2, n_var)."""
        rng, xl, xu = self.rng, self.xl, self.xu
        if not rng.random(1)[0] < SBX_PROB:  # pymoo draws for "crossover or not" even at prob 1
            return X.copy()
        rng.random((1, 1))  # the exchange draw: at prob_exch = 1 it never turns the exchange off
        cross = rng.random(self.n_var) < SBX_PROB_VAR
        cross[np.abs(X[0] - X[1]) <= SBX_EPS] = False
        cross[xl == xu] = False
        p1, p2 = X[0, cross], X[1, cross]
        sm = p1 < p2
        y1, y2 = np.where(sm, p1, p2), np.where(sm, p2, p1)
        _xl, _xu = xl[cross], xu[cross]
        eta = np.full(len(p1), self.sbx_eta)
        rand = rng.random(len(p1))

        def betaq_of(beta: FloatArray) -> FloatArray:
            alpha = 2.0 - np.power(beta, -(eta + 1.0))
            mask, mask_not = (rand <= (1.0 / alpha)), (rand > (1.0 / alpha))
            betaq = np.zeros(mask.shape)
            with np.errstate(invalid="ignore", divide="ignore"):
                betaq[mask] = np.power((rand * alpha), (1.0 / (eta + 1.0)))[mask]
                betaq[mask_not] = np.power((1.0 / (2.0 - rand * alpha)), (1.0 / (eta + 1.0)))[mask_not]
            return betaq

        delta = y2 - y1
        c1 = 0.5 * ((y1 + y2) - betaq_of(1.0 + (2.0 * (y1 - _xl) / delta)) * delta)
        c2 = 0.5 * ((y1 + y2) + betaq_of(1.0 + (2.0 * (_xu - y2) / delta)) * delta)
        child1, child2 = np.where(sm, c1, c2), np.where(sm, c2, c1)
        b = np.bitwise_xor(rng.random(len(p1)) < SBX_PROB_BIN, p1 > p2)
        Q = np.copy(X)
        Q[0, cross] = np.where(b, child2, child1)
        Q[1, cross] = np.where(b, child1, child2)
        return _clamp(Q, xl, xu)

    def _pm(self, X: FloatArray) -> FloatArray:
        """Polynomial mutation of the children X (n, n_var), as pymoo's PM(prob=0.9) applies it."""
        rng, xl, xu = self.rng, self.xl, self.xu
        n = len(X)
        mut = rng.random((n, self.n_var)) < self.pm_prob_var
        mut[:, xl == xu] = False
        _xl = np.broadcast_to(xl, X.shape)[mut]
        _xu = np.broadcast_to(xu, X.shape)[mut]
        x = X[mut]
        eta = np.full(len(x), self.pm_eta)
        delta1 = (x - _xl) / (_xu - _xl)
        delta2 = (_xu - x) / (_xu - _xl)
        mut_pow = 1.0 / (eta + 1.0)
        rand = rng.random(x.shape)
        mask = rand <= 0.5
        mask_not = np.logical_not(mask)
        deltaq = np.zeros(x.shape)
        with np.errstate(invalid="ignore"):
            xy = 1.0 - delta1
            val = 2.0 * rand + (1.0 - 2.0 * rand) * (np.power(xy, (eta + 1.0)))
            d = np.power(val, mut_pow) - 1.0
            deltaq[mask] = d[mask]
            xy = 1.0 - delta2
            val = 2.0 * (1.0 - rand) + 2.0 * (rand - 0.5) * (np.power(xy, (eta + 1.0)))
            d = 1.0 - (np.power(val, mut_pow))
            deltaq[mask_not] = d[mask_not]
        Xp = X.copy()
        Xp[mut] = _clamp(x + deltaq * (_xu - _xl), _xl, _xu)
        # Which children are mutated at all (drawn after the mutation itself, as pymoo does).
        keep = rng.random(size=n) <= PM_PROB
        out = X.copy()
        out[keep] = Xp[keep]
        return out

    def _replace(self, k: int, child: FloatArray, f: FloatArray) -> None:
        N = self.neighbors[k]
        w = self.ref_dirs[N, :]
        utopian = self.ideal - 0.0
        fv = (np.abs(self.F[N] - utopian) * w).max(axis=1)
        off_fv = (np.abs(np.repeat(f[None, :], len(N), axis=0) - utopian) * w).max(axis=1)
        improved = N[np.where(off_fv < fv)[0]]
        self.X[improved] = child
        self.F[improved] = f
