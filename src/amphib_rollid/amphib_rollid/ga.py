"""The paper's estimator: a real-coded, bounded genetic algorithm (Fig. 3, eq. 11).

The chromosome is the parameter vector of eq. (11), ``X = {N/Ix, d/Ix, e/Ix, k/Ix, p/Ix}``
(or any library's coefficients) plus the initial state (phi0, phi_dot0), each gene bounded
by its data-scaled search box (clipped to the hard bounds). The fitness is the free-run
output-error cost ``0.5 * sum (phi_model - phi_measured)^2`` (lower is better).

Per generation: tournament selection, blend crossover (BLX-alpha) with probability
``crossover_rate``, Gaussian mutation of each gene with probability ``mutation_rate`` and
standard deviation ``mutation_scale`` times the box width, reflection into the box, and
``elitism`` best individuals copied unchanged. The best cost of every generation is kept
(``history``). All randomness comes from one seeded ``np.random.Generator``; the costs
are evaluated in a fixed order by the deterministic RK4 loop, so the same seed gives the
same result bit for bit.

References
----------
.. [1] Luo, Song & Li (2020), sec. 3.3 and Fig. 3.
.. [2] Eshelman & Schaffer (1993), "Real-coded genetic algorithms and interval-schemata"
   (BLX-alpha).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from amphib_rollid.simulate import Problem

Array = NDArray[np.float64]

__all__ = ['GAConfig', 'GAResult', 'run_ga']


@dataclass(frozen=True)
class GAConfig:
    """Settings of the genetic algorithm (defaults: a 7-gene problem converges to ~1e-3
    relative cost in about 60 generations of 40).

    Parameters
    ----------
    population : int
        Individuals per generation (default 40), >= 4.
    generations : int
        Generations (default 60), >= 1.
    crossover_rate : float
        Probability that a pair is recombined (default 0.9), [0, 1].
    mutation_rate : float
        Per-gene mutation probability (default 0.15), [0, 1].
    mutation_scale : float
        Mutation standard deviation as a fraction of the gene's box (default 0.1),
        (0, 1], shrinking linearly to a tenth of it by the last generation.
    elitism : int
        Best individuals kept unchanged (default 2), 0..population-1.
    tournament : int
        Tournament size of the selection (default 3), >= 2.
    blx_alpha : float
        Blend-crossover extension (default 0.3), [0, 1].
    seed_equation_error : bool
        Put the equation-error regression estimate into the first generation (default
        True; used by RollDecayModel(optimizer='ga')). False: a purely random start.
    """

    population: int = 40
    generations: int = 60
    crossover_rate: float = 0.9
    mutation_rate: float = 0.15
    mutation_scale: float = 0.1
    elitism: int = 2
    tournament: int = 3
    blx_alpha: float = 0.3
    seed_equation_error: bool = True

    def __post_init__(self) -> None:
        checks = [
            ('population', self.population >= 4, '>= 4'),
            ('generations', self.generations >= 1, '>= 1'),
            ('crossover_rate', 0.0 <= self.crossover_rate <= 1.0, 'in [0, 1]'),
            ('mutation_rate', 0.0 <= self.mutation_rate <= 1.0, 'in [0, 1]'),
            ('mutation_scale', 0.0 < self.mutation_scale <= 1.0, 'in (0, 1]'),
            ('elitism', 0 <= self.elitism < self.population, 'in [0, population-1]'),
            ('tournament', self.tournament >= 2, '>= 2'),
            ('blx_alpha', 0.0 <= self.blx_alpha <= 1.0, 'in [0, 1]'),
        ]
        for name, ok, rng in checks:
            if not ok:
                raise ValueError(f'GAConfig.{name} must be {rng}, got {getattr(self, name)}')


@dataclass
class GAResult:
    """Outcome of :func:`run_ga`: best theta, its cost, best cost per generation."""

    theta: Array
    cost: float
    history: list[float] = field(default_factory=list)
    n_evals: int = 0


def _reflect(x: Array, lo: Array, hi: Array) -> Array:
    w = np.maximum(hi - lo, 1e-300)
    y = np.mod(x - lo, 2.0 * w)
    y = np.where(y > w, 2.0 * w - y, y)
    return lo + np.clip(y, 0.0, w)


def run_ga(prob: Problem, cfg: GAConfig, rng: np.random.Generator,
           seeds: list[Array] | None = None) -> GAResult:
    """Minimise the output-error cost of ``prob`` by the GA [1]_.

    Parameters
    ----------
    prob : Problem
    cfg : GAConfig
    rng : numpy.random.Generator
        The only source of randomness (seed it for reproducibility).
    seeds : list of ndarray, optional
        Individuals inserted into the first generation (e.g. a warm start).

    Returns
    -------
    GAResult
    """
    lo, hi = prob.search_lower.copy(), prob.search_upper.copy()
    k = lo.size
    pop = lo + (hi - lo) * rng.random((cfg.population, k))
    for i, s in enumerate(seeds or []):
        if i < cfg.population:
            pop[i] = np.clip(np.asarray(s, dtype=float), prob.lower, prob.upper)
            lo = np.minimum(lo, pop[i])
            hi = np.maximum(hi, pop[i])
    cost = np.array([prob.cost(p) for p in pop])
    n_evals = cfg.population
    hist = [float(np.min(cost))]
    w = hi - lo
    for g in range(cfg.generations):
        order = np.argsort(cost, kind='stable')
        elite = pop[order[:cfg.elitism]]
        elite_c = cost[order[:cfg.elitism]]
        n_child = cfg.population - cfg.elitism
        # tournament selection of 2 parents per child
        cand = rng.integers(0, cfg.population, size=(2 * n_child, cfg.tournament))
        winners = cand[np.arange(2 * n_child), np.argmin(cost[cand], axis=1)]
        pa, pb = pop[winners[:n_child]], pop[winners[n_child:]]
        # BLX-alpha crossover
        cross = rng.random(n_child) < cfg.crossover_rate
        dmin, dmax = np.minimum(pa, pb), np.maximum(pa, pb)
        ext = cfg.blx_alpha * (dmax - dmin)
        u = rng.random((n_child, k))
        child = np.where(cross[:, None], dmin - ext + u * (dmax - dmin + 2.0 * ext), pa)
        # Gaussian mutation, scale shrinking over the run
        frac = 1.0 - 0.9 * g / max(cfg.generations - 1, 1)
        mut = rng.random((n_child, k)) < cfg.mutation_rate
        child = child + mut * rng.standard_normal((n_child, k)) * (cfg.mutation_scale * frac * w)
        child = _reflect(child, lo, hi)
        child_c = np.array([prob.cost(p) for p in child])
        n_evals += n_child
        pop = np.vstack([elite, child])
        cost = np.concatenate([elite_c, child_c])
        cost[~np.isfinite(cost)] = np.inf
        hist.append(float(np.min(cost)))
    best = int(np.argmin(cost))
    return GAResult(theta=pop[best].copy(), cost=float(cost[best]), history=hist,
                    n_evals=n_evals)
