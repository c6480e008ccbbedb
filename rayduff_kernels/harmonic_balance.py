"""Every real solution of the first-order harmonic balance with offset, with its stability.

Ansatz (``../shared/notes/harmonic-balance.md``): x = xi + a*cos(Omega*t) + b*sin(Omega*t),
amplitude A = sqrt(a^2 + b^2), phase phi = atan2(b, a), so x = xi + A*cos(Omega*t - phi).
Projecting the residual of the model on 1, cos and sin over one period gives three
equations R0 = Rc = Rs = 0 in (a, b, xi) (:func:`_residual`); with s = A^2,

    P = cP*s + (gamma - Omega^2) + 3*lambda*xi^2,   Q = eps*mu*Omega + eps*k1*Omega*xi + cQ*s,
    a = (F - alpha*xi)*P/(P^2 + Q^2),   b = (F - alpha*xi)*Q/(P^2 + Q^2),
    G1 = s*(P^2 + Q^2) - (F - alpha*xi)^2 = 0,

and R0 = 0 after substituting a is, multiplied by P^2 + Q^2, a polynomial in xi for fixed s.

DESIGN CHOICE (finding all solutions): rather than Newton from guesses, which misses
branches, the solution set is the intersection of the curves R0*(P^2+Q^2) = 0 and G1 = 0 in
the (s, xi) plane. On a fine grid of amplitudes A in [0, A_max] (uniform in A, so s = A^2 is
dense near 0), all real roots xi_j(s) of the polynomial are computed exactly (companion
eigenvalues, numpy.polynomial arithmetic); the roots are followed from one grid point to
the next, and a sign change of G1 along a followed root brackets a solution, refined with
brentq. Where two roots merge (a fold of the curve in s), a sign change of G1 between them
marks a solution near the fold. Every candidate is polished by Newton on the full (a, b, xi)
system, kept only if its residual vanishes, and duplicates are merged. A = 0 solutions
(F = alpha*xi at an equilibrium gamma*xi + lambda*xi^3 = 0) are added explicitly.

DESIGN CHOICE (A_max): along every branch s*(P^2+Q^2) grows like s^3 (the cubic stiffness
and cubic damping terms of P and Q grow like s) while (F - alpha*xi)^2 stays bounded, so
A_max is first estimated from that asymptote and then doubled until G1 > 0 at A_max on every
branch, i.e. no solution lies beyond. ``amplitude_max`` overrides it.

DESIGN CHOICE (stability): the HB state at t = 0, x(0) = xi + a, v(0) = Omega*b, starts
Newton on the period map z -> Phi(z) (shooting, Jacobian = monodromy - I from
:func:`rayduff_kernels.single.period_map`). If it converges to a periodic orbit near the
HB state, the Floquet multipliers are the eigenvalues of that orbit's monodromy matrix; the
solution is stable iff all have modulus < 1. If shooting does not converge, escapes or ends
far from the HB state (first-order HB is only approximate; some HB solutions have no nearby
true orbit), the monodromy over one period from the HB state itself is used instead, an
approximation; ``shooting_converged`` says which.
"""

from __future__ import annotations

import math
import warnings
from typing import Mapping

import numpy as np
from numpy.polynomial import polynomial as npoly
from scipy.optimize import brentq

from .model import get_field, resolve_fields
from .options import ScanOptions
from .rhs import ROW, coefficient_rows
from .single import period_map, period_samples
from .validation import InputError, Option, check_options

__all__ = ["harmonic_balance", "HB_OPTIONS"]

#: The keyword options of :func:`harmonic_balance` (the amplitude kind offers them too).
HB_OPTIONS = (
    Option("max_branches", "integer", 8, "most harmonic-balance solutions kept per value (smallest A first)",
           minimum=1, maximum=64),
    Option("steps_per_period", "integer", 400,
           "RK4 steps per forcing period of the shooting that decides each branch's stability",
           minimum=4, maximum=100_000),
)
_HB_DEFAULTS = {o.name: o.default for o in HB_OPTIONS}

_GRID = 1500          # amplitude grid points in [0, A_max]
_IMAG_TOL = 1e-7      # |Im root| <= _IMAG_TOL*(1 + |root|) counts as real
_ESCAPE = ScanOptions().escape_radius


def validate_axis(params: Mapping, axis: str, values, *, what: str) -> tuple[np.ndarray, np.ndarray]:
    """Check ``params`` (fixed scalars), ``axis`` (a model parameter) and ``values`` (1-D).

    Returns ``(values, table)``: the values as float64 (n,) and the field table
    (len(FIELDS), n) of :func:`rayduff_kernels.model.resolve_fields` with the axis varying.
    Raises ``ValueError`` naming the offending field.
    """
    params = dict(params or {})
    field = get_field(axis)
    if field.name in ("x0", "v0"):
        raise InputError((field.name,), f"{what} does not take an initial condition as its axis", code="not_allowed",
                         quote=True)
    fixed = {get_field(k).name: v for k, v in params.items()}
    if len(fixed) != len(params):
        raise InputError(("lambda",), "given twice (as 'lambda' and 'lam')", code="conflict", quote=True)
    if field.name in fixed:
        raise InputError((field.name,), "given both as the axis and as a fixed parameter", code="conflict", quote=True)
    for name, value in fixed.items():
        if np.ndim(value) != 0:
            raise InputError((name,), "fixed parameters must be scalars (only the axis varies)", quote=True)
    try:
        arr = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError((field.name,), "values must be numbers", quote=True) from None
    if arr.ndim != 1:
        raise InputError((field.name,), f"values must be one-dimensional, got shape {arr.shape}", quote=True)
    _, table = resolve_fields({**fixed, field.name: arr})
    return arr, table


def harmonic_balance(
    params: Mapping,
    axis: str,
    values,
    *,
    amplitude_max: float | None = None,
    max_branches: int = _HB_DEFAULTS["max_branches"],
    steps_per_period: int = _HB_DEFAULTS["steps_per_period"],
) -> dict[str, np.ndarray]:
    """All real first-order harmonic-balance solutions along one parameter axis.

    ``params``: fixed scalar parameters by public name (missing ones take the defaults);
    ``axis``: the varied parameter (any model parameter: ``F``, ``Omega``, ``gamma``, ...);
    ``values``: its values, 1-D, length n. ``amplitude_max`` bounds the amplitudes searched
    (default: automatic, see the module notes); ``steps_per_period``: RK4 steps per forcing
    period of the stability shooting.

    Returns a dict of arrays of shape (n, max_branches), solutions sorted by A ascending and
    padded with NaN (False for the booleans), all dimensionless:

    - ``A``: amplitude (>= 0); ``xi``: offset; ``phase``: phi in radians, in (-pi, pi], with
      x = xi + A*cos(Omega*t - phi) (0 when A = 0);
    - ``stable`` (bool): all Floquet multipliers inside the unit circle;
    - ``floquet``: the largest modulus of the Floquet multipliers (inf if the orbit escaped);
    - ``shooting_converged`` (bool): the multipliers are those of a true periodic orbit found
      by shooting from the HB state (False: of the HB state's own one-period map).

    More than ``max_branches`` solutions at one value: the ones of smallest A are kept and a
    warning is issued. Raises ``ValueError`` naming the field for bad input.
    """
    checked = check_options(HB_OPTIONS, {"max_branches": max_branches, "steps_per_period": steps_per_period})
    max_branches, steps_per_period = checked["max_branches"], checked["steps_per_period"]
    if amplitude_max is not None and not (np.isfinite(amplitude_max) and amplitude_max > 0):
        raise InputError(("amplitude_max",), f"must be a positive number, got {amplitude_max!r}", quote=True)
    vals, table = validate_axis(params, axis, values, what="harmonic balance")
    n, m = vals.size, int(max_branches)
    coeffs = coefficient_rows(table)
    omegas = table[ROW["Omega"]]
    out = {
        "A": np.full((n, m), np.nan),
        "xi": np.full((n, m), np.nan),
        "phase": np.full((n, m), np.nan),
        "stable": np.zeros((n, m), dtype=bool),
        "floquet": np.full((n, m), np.nan),
        "shooting_converged": np.zeros((n, m), dtype=bool),
    }
    for i in range(n):
        c = np.ascontiguousarray(coeffs[:, i])
        sols = solve_point(c, omegas[i], amplitude_max)
        if len(sols) > m:
            warnings.warn(f"harmonic_balance: {len(sols)} solutions at {axis} = {vals[i]}; kept the {m} smallest A")
            sols = sols[:m]
        for j, (a, b, xi) in enumerate(sols):
            mult, shot = floquet(c, omegas[i], a, b, xi, int(steps_per_period))
            out["A"][i, j] = math.hypot(a, b)
            out["xi"][i, j] = xi
            out["phase"][i, j] = math.atan2(b, a) if (a != 0.0 or b != 0.0) else 0.0
            out["floquet"][i, j] = mult
            out["stable"][i, j] = mult < 1.0
            out["shooting_converged"][i, j] = shot
    return out


class _Coefficients:
    """The HB equations' coefficients at one parameter point (see the module notes)."""

    def __init__(self, c: np.ndarray, W: float):
        em, eb, ek1, ek2, g, al, lam, F = (float(t) for t in c)
        self.W, self.g, self.al, self.lam, self.F, self.ek1 = W, g, al, lam, F, ek1
        self.cP = ek2 * W * W / 4.0 + 0.75 * lam      # P = cP*s + P0 + 3*lam*xi^2
        self.P0 = g - W * W
        self.Q0 = em * W                              # Q = Q0 + ek1*W*xi + cQ*s
        self.Qx = ek1 * W
        self.cQ = -0.75 * em * W ** 3
        self.cR = ek2 * W * W / 2.0 + 1.5 * lam       # R0 = eb*W^2*s/2 + al*a/2 + lam*xi^3 + xi*(g + cR*s)
        self.cB = eb * W * W / 2.0

    def polys(self, s):
        """R0*D and G1 as polynomials in xi, coefficients low power first, for each s.

        ``s`` scalar or (N,): returns R (N, 8) and G (N, 5), with D = P^2 + Q^2 and
        C = F - alpha*xi.
        """
        s = np.atleast_1d(np.asarray(s, dtype=np.float64))
        z, one = np.zeros_like(s), np.ones_like(s)
        P = np.stack([self.cP * s + self.P0, z, 3.0 * self.lam * one], axis=1)
        Q = np.stack([self.Q0 + self.cQ * s, self.Qx * one], axis=1)
        D = _pad(_conv(P, P), 5) + _pad(_conv(Q, Q), 5)
        C = np.stack([self.F * one, -self.al * one], axis=1)
        base = np.stack([self.cB * s, self.g + self.cR * s, z, self.lam * one], axis=1)
        if self.al == 0.0:
            # DESIGN CHOICE: with alpha = 0 the factor D > 0 drops out (keeps its complex
            # roots, and the rare real ones where P = Q = 0, out of the branch set).
            R = _pad(base, 8)
        else:
            R = _conv(base, D) + _pad(0.5 * self.al * _conv(C, P), 8)
        G = s[:, None] * D - _pad(_conv(C, C), 5)
        return R, G

    def residual(self, z: np.ndarray) -> np.ndarray:
        a, b, xi = z
        s = a * a + b * b
        P = self.cP * s + self.P0 + 3.0 * self.lam * xi * xi
        Q = self.Q0 + self.Qx * xi + self.cQ * s
        return np.array([
            self.cB * s + 0.5 * self.al * a + self.lam * xi ** 3 + xi * (self.g + self.cR * s),
            a * P + b * Q + self.al * xi - self.F,
            b * P - a * Q,
        ])

    def jacobian(self, z: np.ndarray) -> np.ndarray:
        a, b, xi = z
        s = a * a + b * b
        P = self.cP * s + self.P0 + 3.0 * self.lam * xi * xi
        Q = self.Q0 + self.Qx * xi + self.cQ * s
        Pa, Pb, Px = 2 * a * self.cP, 2 * b * self.cP, 6.0 * self.lam * xi
        Qa, Qb, Qx = 2 * a * self.cQ, 2 * b * self.cQ, self.Qx
        return np.array([
            [2 * a * self.cB + 0.5 * self.al + 2 * a * xi * self.cR, 2 * b * self.cB + 2 * b * xi * self.cR,
             3 * self.lam * xi * xi + self.g + self.cR * s],
            [P + a * Pa + b * Qa, a * Pb + Q + b * Qb, a * Px + b * Qx + self.al],
            [b * Pa - Q - a * Qa, P + b * Pb - a * Qb, b * Px - a * Qx],
        ])

    def state(self, s: float, xi: float) -> np.ndarray:
        """(a, b, xi) from a point (s, xi) of the branch set (phase from Rc = Rs = 0)."""
        P = self.cP * s + self.P0 + 3.0 * self.lam * xi * xi
        Q = self.Q0 + self.Qx * xi + self.cQ * s
        D = P * P + Q * Q
        C = self.F - self.al * xi
        if D == 0.0:
            return np.array([math.sqrt(max(s, 0.0)), 0.0, xi])
        return np.array([C * P / D, C * Q / D, xi])


def _conv(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Row-wise product of polynomials (N, m) x (N, n) -> (N, m + n - 1), low power first."""
    out = np.zeros((p.shape[0], p.shape[1] + q.shape[1] - 1))
    for j in range(p.shape[1]):
        out[:, j : j + q.shape[1]] += p[:, j : j + 1] * q
    return out


def _pad(p: np.ndarray, n: int) -> np.ndarray:
    return np.pad(p, ((0, 0), (0, n - p.shape[1])))


def _real_roots(poly: np.ndarray) -> np.ndarray:
    """Sorted real roots of one polynomial (coefficients low power first)."""
    poly = np.trim_zeros(np.asarray(poly, dtype=np.float64), "b")
    if poly.size < 2:
        return np.empty(0)
    r = npoly.polyroots(poly)
    return np.sort(r[np.abs(r.imag) <= _IMAG_TOL * (1.0 + np.abs(r))].real)


def _real_roots_rows(polys: np.ndarray) -> list[np.ndarray]:
    """Sorted real roots of each row of (N, d+1): batched companion eigenvalues."""
    n = polys.shape[0]
    nonzero = np.flatnonzero(np.any(polys != 0.0, axis=0))
    if nonzero.size == 0 or nonzero[-1] == 0:
        return [np.empty(0) for _ in range(n)]
    d = int(nonzero[-1])
    lead = polys[:, d]
    regular = np.abs(lead) > 1e-13 * np.max(np.abs(polys[:, : d + 1]), axis=1)
    comp = np.zeros((n, d, d))
    comp[:, np.arange(1, d), np.arange(d - 1)] = 1.0
    safe = np.where(regular, lead, 1.0)
    comp[:, :, -1] = -polys[:, :d] / safe[:, None]
    eig = np.linalg.eigvals(comp)
    out = []
    for i in range(n):
        if regular[i]:
            r = eig[i]
            out.append(np.sort(r[np.abs(r.imag) <= _IMAG_TOL * (1.0 + np.abs(r))].real))
        else:
            out.append(_real_roots(polys[i]))
    return out


def _roots_on_grid(k: _Coefficients, s_grid: np.ndarray):
    """Sorted real xi roots of R0*D at each s, and G1 at each of them."""
    R, G = k.polys(s_grid)
    roots = _real_roots_rows(R)
    counts = np.array([r.size for r in roots])
    flat = np.concatenate(roots) if roots else np.empty(0)
    rows = np.repeat(np.arange(len(roots)), counts)
    vals = np.zeros_like(flat)
    for j in range(G.shape[1] - 1, -1, -1):  # Horner, every root at once
        vals = vals * flat + G[rows, j]
    gvals = np.split(vals, np.cumsum(counts)[:-1])
    return roots, gvals


def _amplitude_max(k: _Coefficients) -> float:
    lead = math.hypot(k.cP, k.cQ)
    xi_scale = 1.0 + (math.sqrt(abs(k.g / k.lam)) if k.lam != 0 else 1.0)
    cmax = abs(k.F) + abs(k.al) * xi_scale
    if lead > 0:
        s = (cmax * cmax / (lead * lead)) ** (1.0 / 3.0)
    else:
        s = cmax * cmax / max(k.P0 ** 2 + k.Q0 ** 2, 1e-12)
    A = 2.0 * math.sqrt(s) + 0.1
    for _ in range(60):
        R, G = k.polys(A * A)
        r = _real_roots(R[0])
        if np.all(npoly.polyval(r, G[0]) > 0):
            return A
        A *= 2.0
    return A


def _match(r0: np.ndarray, r1: np.ndarray):
    """Pair the roots of two neighbouring grid points; unpaired neighbours are fold pairs.

    Returns (pairs, folds_0, folds_1): index pairs (i0, i1), and the adjacent index pairs of
    r0 (resp. r1) that merged and vanished between the two grid points.
    """
    i0, i1 = list(range(len(r0))), list(range(len(r1)))
    folds0, folds1 = [], []
    # DESIGN CHOICE: roots appear and vanish in adjacent pairs at folds; drop from the larger
    # set the adjacent pair closest together until the counts agree, then pair in order.
    while len(i0) != len(i1):
        big, rb, folds = (i0, r0, folds0) if len(i0) > len(i1) else (i1, r1, folds1)
        if len(big) < 2:
            big.clear()
            continue
        gaps = [rb[big[j + 1]] - rb[big[j]] for j in range(len(big) - 1)]
        j = int(np.argmin(gaps))
        folds.append((big[j], big[j + 1]))
        del big[j : j + 2]
    return list(zip(i0, i1)), folds0, folds1


def _branch_root(k: _Coefficients, s: float, guess: float) -> float:
    r = _real_roots(k.polys(s)[0][0])
    if r.size == 0:
        return guess
    return float(r[np.argmin(np.abs(r - guess))])


def _newton(k: _Coefficients, z: np.ndarray, iters: int = 60):
    scale = 1.0 + abs(k.F) + abs(k.g) + k.W * k.W
    for _ in range(iters):
        r = k.residual(z)
        if np.max(np.abs(r)) <= 1e-13 * scale:
            break
        try:
            dz = np.linalg.solve(k.jacobian(z), -r)
        except np.linalg.LinAlgError:
            break
        z = z + dz
        if not np.all(np.isfinite(z)):
            return None
    r = k.residual(z)
    return z if np.max(np.abs(r)) <= 1e-9 * scale else None


def solve_point(c: np.ndarray, W: float, amplitude_max: float | None = None) -> list[np.ndarray]:
    """All real HB solutions (a, b, xi) at one parameter point, sorted by A ascending."""
    k = _Coefficients(c, W)
    A_max = float(amplitude_max) if amplitude_max is not None else _amplitude_max(k)
    s_grid = np.linspace(0.0, A_max, _GRID) ** 2
    roots, gvals = _roots_on_grid(k, s_grid)
    candidates: list[np.ndarray] = []

    # A = 0: an equilibrium of the unforced stiffness with F = alpha*xi.
    for xi in _real_roots(np.array([0.0, k.g, 0.0, k.lam])) if (k.g != 0 or k.lam != 0) else [0.0]:
        if abs(k.F - k.al * xi) <= 1e-12 * (1.0 + abs(k.F)):
            candidates.append(np.array([0.0, 0.0, xi]))

    for q in range(len(s_grid) - 1):
        r0, r1, g0, g1 = roots[q], roots[q + 1], gvals[q], gvals[q + 1]
        pairs, folds0, folds1 = _match(r0, r1)
        for j0, j1 in pairs:
            if g1[j1] == 0.0:
                candidates.append(k.state(s_grid[q + 1], r1[j1]))
            if g0[j0] * g1[j1] < 0.0:
                sa, sb, xa, xb = s_grid[q], s_grid[q + 1], r0[j0], r1[j1]

                def along(s):
                    guess = xa + (xb - xa) * (s - sa) / (sb - sa)
                    xi = _branch_root(k, s, guess)
                    return npoly.polyval(xi, k.polys(s)[1][0])

                try:
                    s_star = brentq(along, sa, sb, xtol=1e-15, rtol=1e-13)
                except ValueError:
                    s_star = 0.5 * (sa + sb)
                guess = xa + (xb - xa) * (s_star - sa) / (sb - sa)
                candidates.append(k.state(s_star, _branch_root(k, s_star, guess)))
        for folds, r, g, s in ((folds0, r0, g0, s_grid[q]), (folds1, r1, g1, s_grid[q + 1])):
            for ja, jb in folds:
                if g[ja] * g[jb] <= 0.0:
                    for xi in (r[ja], 0.5 * (r[ja] + r[jb]), r[jb]):
                        candidates.append(k.state(s, xi))

    sols: list[np.ndarray] = []
    for z in candidates:
        z = _newton(k, z)
        if z is None:
            continue
        if z[0] ** 2 + z[1] ** 2 > (1.5 * A_max) ** 2 and amplitude_max is not None:
            continue
        if any(np.max(np.abs(z - y)) <= 1e-7 * (1.0 + np.max(np.abs(y))) for y in sols):
            continue
        sols.append(z)
    sols.sort(key=lambda z: (math.hypot(z[0], z[1]), z[2]))
    return sols


def floquet(c: np.ndarray, W: float, a: float, b: float, xi: float, n_steps: int) -> tuple[float, bool]:
    """Largest |Floquet multiplier| of the periodic orbit near the HB solution, and whether
    shooting found that orbit (see the module notes)."""
    z_hb = np.array([xi + a, W * b])
    A = math.hypot(a, b)
    z = z_hb.copy()
    weight = np.array([1.0, 1.0 / W])  # compare x and v/Omega on the same footing
    for _ in range(40):
        x1, v1, M, escaped = period_map(z[0], z[1], c, W, n_steps, _ESCAPE)
        if escaped:
            break
        r = np.array([x1, v1]) - z
        if np.max(np.abs(r * weight)) <= 1e-11 * (1.0 + np.max(np.abs(z * weight))):
            if _near(c, W, z, n_steps, np.array([a, b, xi])):
                return float(np.max(np.abs(np.linalg.eigvals(M)))), True
            break
        try:
            dz = np.linalg.solve(M - np.eye(2), -r)
        except np.linalg.LinAlgError:
            break
        # keep Newton near the HB state: limit each step
        size = np.max(np.abs(dz * weight))
        limit = 0.5 * A + 0.1
        if size > limit:
            dz *= limit / size
        z = z + dz
        if not np.all(np.isfinite(z)):
            break
    # DESIGN CHOICE: no periodic orbit found near the HB state: use the monodromy of one
    # period from the HB state itself (an approximation of the true orbit's multipliers).
    _, _, M, escaped = period_map(z_hb[0], z_hb[1], c, W, n_steps, _ESCAPE)
    if escaped:
        return math.inf, False
    return float(np.max(np.abs(np.linalg.eigvals(M)))), False


def _near(c: np.ndarray, W: float, z: np.ndarray, n_steps: int, hb: np.ndarray) -> bool:
    """Whether the periodic orbit through z at t = 0 is the one the HB solution describes.

    DESIGN CHOICE: compared through its own first-harmonic content (a, b, xi) over one
    period, not through the state at t = 0, which a small phase error moves a lot; the
    tolerance 0.3*A + 0.05 allows for the error of first-order HB at large amplitude while
    telling apart the distinct orbits of one parameter point.
    """
    xs, escaped = period_samples(z[0], z[1], c, W, n_steps, _ESCAPE)
    if escaped:
        return False
    th = 2.0 * np.pi * np.arange(n_steps) / n_steps
    own = np.array([2.0 * np.mean(xs * np.cos(th)), 2.0 * np.mean(xs * np.sin(th)), np.mean(xs)])
    return bool(np.max(np.abs(own - hb)) <= 0.3 * math.hypot(hb[0], hb[1]) + 0.05)
