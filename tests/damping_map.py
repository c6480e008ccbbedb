"""A Lyapunov map whose regime boundary is a straight line known in closed form, for the refinement tests.

At gamma = -1, lambda = 1 (a double well), beta = k2 = alpha = F = 0, the state (x, v) = (1, 0)
is a fixed point of the model exactly (every term of the equation vanishes there, in floating
point too), and an orbit started on it stays there. Linearised about it, y = x - 1 obeys

    y'' + eps*(mu + k1)*y' + (gamma + 3*lambda)*y = 0,   gamma + 3*lambda = 2

(the Rayleigh term gives eps*mu*y', the k1 term eps*k1*x*y' = eps*k1*y'; the beta and k2 terms
are quadratic in y'), so its two Lyapunov exponents are the real part of the eigenvalues,
-eps*(mu + k1)/2 (underdamped while eps*|mu + k1| < 2*sqrt(2)). The damping mu + k1 decides
decay or growth, and the kernels label the point chaotic exactly where the largest exponent
exceeds ``chaos_threshold`` (0.01 by default; the lyapunov kind records no samples, so a bounded
orbit is chaotic or quasiperiodic by its exponent alone): the regime boundary in the (mu, k1)
plane is the straight line mu + k1 = -2*0.01/eps, at 45 degrees to both axes.

The grid of ``inputs(n)`` puts that line half a grid step (in mu + k1) from every point, more
than the exponent's finite-window error (at most 0.0031 over 2000 random points of this map
with these options, 40 recorded periods), so the kernels' label is the closed form's at every
grid point.
"""

from __future__ import annotations

import numpy as np

#: The map's fixed parameters: the orbit sits on the fixed point (1, 0).
PARAMS = {"eps": 1.0, "gamma": -1.0, "lambda": 1.0, "beta": 0.0, "k2": 0.0, "alpha": 0.0, "F": 0.0, "Omega": 1.0,
          "x0": 1.0, "v0": 0.0}
#: Short windows: the exponent converges like 1/window at a fixed point (no transient to lose).
OPTIONS = {"transient_periods": 5, "periods": 40, "warmup_periods": 5}
CHAOS_THRESHOLD = 0.01  # the kernels' default
#: Largest error of the finite-window exponent against -(mu + k1)/2 over this map (see above).
WINDOW_ERROR = 0.004


def inputs(n: int, levels: int, **options) -> dict:
    """The map at ``n`` x ``n`` points over mu in [-1, 1] and k1 shifted so that mu + k1 + 0.02 is
    an odd multiple of half the step at every point; a refined request of ``levels`` levels."""
    h = 2.0 / (n - 1)
    return {"params": dict(PARAMS),
            "axes": {"mu": {"start": -1.0, "stop": 1.0, "num": n},
                     "k1": {"start": -1.0 - 2 * CHAOS_THRESHOLD + h / 2, "stop": 1.0 - 2 * CHAOS_THRESHOLD + h / 2,
                            "num": n}},
            "options": {**OPTIONS, "refine": True, "refine_levels": levels, **options}}


def damping(ds) -> np.ndarray:
    """mu + k1 over the dataset's grid (mu, k1)."""
    return ds["mu"].values[:, None] + ds["k1"].values[None, :]


def growth_side(ds) -> np.ndarray:
    """True where the closed form puts the point on the chaotic side: -(mu + k1)/2 > threshold."""
    return -damping(ds) / 2.0 > CHAOS_THRESHOLD


def exponent(ds) -> np.ndarray:
    """The closed-form largest exponent -(mu + k1)/2 (eps = 1)."""
    return -damping(ds) / 2.0
