"""A Lyapunov map whose regime boundary is a straight line known in closed form, for the refinement tests.

At gamma = -1, lambda = 1 (a double well), beta = k2 = alpha = F = 0, the state (x, v) = (1, 0)
is a fixed point of the model exactly (every term of the equation vanishes there, in floating
point too), and an orbit started on it stays there. Linearised about it, y = x - 1 obeys

    y'' + eps*(mu + k1)*y' + (gamma + 3*lambda)*y = 0,   gamma + 3*lambda = 2

(the Rayleigh term gives eps*mu*y', the k1 term eps*k1*x*y' = eps*k1*y'; the beta and k2 terms
are quadratic in y'), so its two Lyapunov exponents are the real part of the eigenvalues,
-eps*(mu + k1)/2 (underdamped while eps*|mu + k1| < 2*sqrt(2)). The damping mu + k1 decides
decay or growth. The orbit repeats every period (it never moves), so the kernels' rules
(rayduff_kernels/classify.py) label it periodic (period 1) where the fixed point attracts, and
unsettled where its exponent is significantly positive (a cycle that repels is not an
attractor): the regime boundary in the (mu, k1) plane is the straight line mu + k1 = 0, at 45
degrees to both axes.

The grid of ``inputs(n)`` puts that line half a grid step (in mu + k1) from every point. At the
finest grid of the tests (257 points a side) the nearest points have |lle| = 0.00195, 3.5
standard errors of the 200-period window (0.00056, measured at d = +-0.0039), and the
exponent's window error is below 0.0002, so the kernels' label is the closed form's at every
grid point.
"""

from __future__ import annotations

import numpy as np

#: The map's fixed parameters: the orbit sits on the fixed point (1, 0).
PARAMS = {"eps": 1.0, "gamma": -1.0, "lambda": 1.0, "beta": 0.0, "k2": 0.0, "alpha": 0.0, "F": 0.0, "Omega": 1.0,
          "x0": 1.0, "v0": 0.0}
#: Fixed windows, 200 periods: the exponent's standard error falls like 1/window at a fixed point
#: (no transient to lose), and must be a third of the nearest points' |lle| (see above).
OPTIONS = {"transient_periods": 5, "periods": 200, "warmup_periods": 5, "duration": "fixed"}
#: The labels on each side of the line (rayduff_kernels.types.Regime): attracting, repelling.
DECAY_LABEL, GROWTH_LABEL = 1, 4
#: Bound on the error of the finite-window exponent against -(mu + k1)/2 over this map (see above).
WINDOW_ERROR = 0.004


def inputs(n: int, levels: int, **options) -> dict:
    """The map at ``n`` x ``n`` points over mu in [-1, 1] and k1 shifted so that mu + k1 is an
    odd multiple of half the step at every point; a refined request of ``levels`` levels."""
    h = 2.0 / (n - 1)
    return {"params": dict(PARAMS),
            "axes": {"mu": {"start": -1.0, "stop": 1.0, "num": n},
                     "k1": {"start": -1.0 + h / 2, "stop": 1.0 + h / 2, "num": n}},
            "options": {**OPTIONS, "refine": True, "refine_levels": levels, **options}}


def damping(ds) -> np.ndarray:
    """mu + k1 over the dataset's grid (mu, k1)."""
    return ds["mu"].values[:, None] + ds["k1"].values[None, :]


def growth_side(ds) -> np.ndarray:
    """True where the closed form puts the point on the growth side: -(mu + k1)/2 > 0."""
    return damping(ds) < 0.0


def exponent(ds) -> np.ndarray:
    """The closed-form largest exponent -(mu + k1)/2 (eps = 1)."""
    return -damping(ds) / 2.0
