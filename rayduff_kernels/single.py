"""One trajectory at a time: a scalar RK4 integrator of the model, optionally with the
variational equations (the monodromy matrix over one forcing period).

Used by :mod:`rayduff_kernels.sweep` (continuation from one parameter value to the next)
and by :mod:`rayduff_kernels.harmonic_balance` (shooting for periodic orbits and their
Floquet multipliers). The batch kernels live elsewhere; this module favours clarity.

Everything is dimensionless. A period T = 2*pi/Omega is split into ``n_steps`` equal RK4
steps h = T/n_steps, so the state after each period is exactly x(nT), v(nT), and the
forcing at the stage times t = k*h/2 is cos(Omega*k*h/2) = cos(pi*k/n_steps), the same in
every period and for every Omega: it is tabulated once (:func:`forcing_table`).

``coeffs`` is one column of :func:`rayduff_kernels.rhs.coefficient_rows`, a float64 array
of length ``rhs.N_COEFFS`` (em, eb, ek1, ek2, g, al, lam, F).

Escape: after every step, a state with |x| > radius, |v| > radius or a non-finite value
stops the integration and is reported as escaped.

DESIGN CHOICE: the tangent (variational) equations are integrated with the same RK4 stages
as the state, so the returned monodromy matrix is the exact Jacobian of the discrete
period map; Newton on the period map (shooting) then converges quadratically.

The compiled entry points release the GIL (``nogil=True``), as the batch kernel's does
(:mod:`rayduff_kernels.fixed_runner` says why).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .rhs import acc, dadv, dadx

__all__ = ["forcing_table", "advance", "advance_extrema", "period_map", "period_samples", "period_map_tangents",
           "N_DIRECTION"]


@njit(cache=True, nogil=True)
def forcing_table(n_steps):
    """cos(Omega*t) at the RK4 stage times t = k*h/2, k = 0..2*n_steps (shape (2*n_steps+1,))."""
    tab = np.empty(2 * n_steps + 1)
    for k in range(2 * n_steps + 1):
        tab[k] = math.cos(math.pi * k / n_steps)
    return tab


@njit
def _bounded(x, v, radius):
    # False for NaN as well: comparisons with NaN are False.
    return abs(x) <= radius and abs(v) <= radius


@njit
def _rk4(x, v, h, c0, ch, c1, em, eb, ek1, ek2, g, al, lam, F):
    """One RK4 step of (x, v)' = (v, a) from stage forcings c0 (t), ch (t + h/2), c1 (t + h)."""
    h2 = 0.5 * h
    kx1 = v
    kv1 = acc(x, v, c0, em, eb, ek1, ek2, g, al, lam, F)
    kx2 = v + h2 * kv1
    kv2 = acc(x + h2 * kx1, kx2, ch, em, eb, ek1, ek2, g, al, lam, F)
    kx3 = v + h2 * kv2
    kv3 = acc(x + h2 * kx2, kx3, ch, em, eb, ek1, ek2, g, al, lam, F)
    kx4 = v + h * kv3
    kv4 = acc(x + h * kx3, kx4, c1, em, eb, ek1, ek2, g, al, lam, F)
    x_new = x + h / 6.0 * (kx1 + 2.0 * kx2 + 2.0 * kx3 + kx4)
    v_new = v + h / 6.0 * (kv1 + 2.0 * kv2 + 2.0 * kv3 + kv4)
    return x_new, v_new


@njit(cache=True, nogil=True)
def advance(x, v, coeffs, Omega, n_steps, periods, radius):
    """Integrate ``periods`` forcing periods from (x, v) at t = 0 (mod T).

    Returns ``(x, v, escaped)``: the state at the end (or at the step where it escaped) and
    whether it escaped.
    """
    em, eb, ek1, ek2, g, al, lam, F = (
        coeffs[0], coeffs[1], coeffs[2], coeffs[3], coeffs[4], coeffs[5], coeffs[6], coeffs[7]
    )
    tab = forcing_table(n_steps)
    h = 2.0 * math.pi / Omega / n_steps
    if not _bounded(x, v, radius):
        return x, v, True
    for _ in range(periods):
        for i in range(n_steps):
            x, v = _rk4(x, v, h, tab[2 * i], tab[2 * i + 1], tab[2 * i + 2], em, eb, ek1, ek2, g, al, lam, F)
            if not _bounded(x, v, radius):
                return x, v, True
    return x, v, False


@njit(cache=True, nogil=True)
def advance_extrema(x, v, coeffs, Omega, n_steps, transient, periods, radius):
    """Integrate ``transient`` periods unrecorded, then ``periods`` periods recording the
    smallest and largest x over every step (the starting point included).

    Returns ``(x, v, xmin, xmax, escaped)``; xmin, xmax are NaN if it escaped.
    """
    x, v, escaped = advance(x, v, coeffs, Omega, n_steps, transient, radius)
    if escaped:
        return x, v, np.nan, np.nan, True
    em, eb, ek1, ek2, g, al, lam, F = (
        coeffs[0], coeffs[1], coeffs[2], coeffs[3], coeffs[4], coeffs[5], coeffs[6], coeffs[7]
    )
    tab = forcing_table(n_steps)
    h = 2.0 * math.pi / Omega / n_steps
    xmin = x
    xmax = x
    for _ in range(periods):
        for i in range(n_steps):
            x, v = _rk4(x, v, h, tab[2 * i], tab[2 * i + 1], tab[2 * i + 2], em, eb, ek1, ek2, g, al, lam, F)
            if not _bounded(x, v, radius):
                return x, v, np.nan, np.nan, True
            if x < xmin:
                xmin = x
            if x > xmax:
                xmax = x
    return x, v, xmin, xmax, False


@njit(cache=True, nogil=True)
def period_map(x, v, coeffs, Omega, n_steps, radius):
    """One forcing period from (x, v) at t = 0 (mod T), with the variational equations.

    Returns ``(x1, v1, M, escaped)``: the state after one period and the 2x2 monodromy
    matrix M = d(x1, v1)/d(x, v) (float64, shape (2, 2)); M is NaN if it escaped.
    """
    # UNROLLED RK4: the state's and the two tangent columns' stages spelled out, sharing each stage's
    # Jacobian (the monodromy is the exact derivative of these very stages)
    em, eb, ek1, ek2, g, al, lam, F = (
        coeffs[0], coeffs[1], coeffs[2], coeffs[3], coeffs[4], coeffs[5], coeffs[6], coeffs[7]
    )
    tab = forcing_table(n_steps)
    h = 2.0 * math.pi / Omega / n_steps
    h2 = 0.5 * h
    M = np.empty((2, 2))
    # Columns (p, q) of the tangent map: d/dx0 and d/dv0.
    px, pv, qx, qv = 1.0, 0.0, 0.0, 1.0
    if not _bounded(x, v, radius):
        M[:] = np.nan
        return x, v, M, True
    for i in range(n_steps):
        c0, ch, c1 = tab[2 * i], tab[2 * i + 1], tab[2 * i + 2]
        # stage 1
        kx1 = v
        kv1 = acc(x, v, c0, em, eb, ek1, ek2, g, al, lam, F)
        jx = dadx(x, v, c0, em, eb, ek1, ek2, g, al, lam)
        jv = dadv(x, v, em, eb, ek1, ek2)
        kpx1, kpv1 = pv, jx * px + jv * pv
        kqx1, kqv1 = qv, jx * qx + jv * qv
        # stage 2
        x2, v2 = x + h2 * kx1, v + h2 * kv1
        kx2 = v2
        kv2 = acc(x2, v2, ch, em, eb, ek1, ek2, g, al, lam, F)
        jx = dadx(x2, v2, ch, em, eb, ek1, ek2, g, al, lam)
        jv = dadv(x2, v2, em, eb, ek1, ek2)
        px2, pv2 = px + h2 * kpx1, pv + h2 * kpv1
        qx2, qv2 = qx + h2 * kqx1, qv + h2 * kqv1
        kpx2, kpv2 = pv2, jx * px2 + jv * pv2
        kqx2, kqv2 = qv2, jx * qx2 + jv * qv2
        # stage 3
        x3, v3 = x + h2 * kx2, v + h2 * kv2
        kx3 = v3
        kv3 = acc(x3, v3, ch, em, eb, ek1, ek2, g, al, lam, F)
        jx = dadx(x3, v3, ch, em, eb, ek1, ek2, g, al, lam)
        jv = dadv(x3, v3, em, eb, ek1, ek2)
        px3, pv3 = px + h2 * kpx2, pv + h2 * kpv2
        qx3, qv3 = qx + h2 * kqx2, qv + h2 * kqv2
        kpx3, kpv3 = pv3, jx * px3 + jv * pv3
        kqx3, kqv3 = qv3, jx * qx3 + jv * qv3
        # stage 4
        x4, v4 = x + h * kx3, v + h * kv3
        kx4 = v4
        kv4 = acc(x4, v4, c1, em, eb, ek1, ek2, g, al, lam, F)
        jx = dadx(x4, v4, c1, em, eb, ek1, ek2, g, al, lam)
        jv = dadv(x4, v4, em, eb, ek1, ek2)
        px4, pv4 = px + h * kpx3, pv + h * kpv3
        qx4, qv4 = qx + h * kqx3, qv + h * kqv3
        kpx4, kpv4 = pv4, jx * px4 + jv * pv4
        kqx4, kqv4 = qv4, jx * qx4 + jv * qv4
        s = h / 6.0
        x = x + s * (kx1 + 2.0 * kx2 + 2.0 * kx3 + kx4)
        v = v + s * (kv1 + 2.0 * kv2 + 2.0 * kv3 + kv4)
        px = px + s * (kpx1 + 2.0 * kpx2 + 2.0 * kpx3 + kpx4)
        pv = pv + s * (kpv1 + 2.0 * kpv2 + 2.0 * kpv3 + kpv4)
        qx = qx + s * (kqx1 + 2.0 * kqx2 + 2.0 * kqx3 + kqx4)
        qv = qv + s * (kqv1 + 2.0 * kqv2 + 2.0 * kqv3 + kqv4)
        if not _bounded(x, v, radius):
            M[:] = np.nan
            return x, v, M, True
    M[0, 0] = px
    M[1, 0] = pv
    M[0, 1] = qx
    M[1, 1] = qv
    return x, v, M, False


@njit(cache=True, nogil=True)
def period_samples(x, v, coeffs, Omega, n_steps, radius):
    """x at t = k*h, k = 0..n_steps-1, over one forcing period from (x, v) at t = 0 (mod T).

    Returns ``(xs, escaped)``, ``xs`` float64 of shape (n_steps,) (NaN after an escape).
    """
    em, eb, ek1, ek2, g, al, lam, F = (
        coeffs[0], coeffs[1], coeffs[2], coeffs[3], coeffs[4], coeffs[5], coeffs[6], coeffs[7]
    )
    tab = forcing_table(n_steps)
    h = 2.0 * math.pi / Omega / n_steps
    xs = np.full(n_steps, np.nan)
    for i in range(n_steps):
        if not _bounded(x, v, radius):
            return xs, True
        xs[i] = x
        x, v = _rk4(x, v, h, tab[2 * i], tab[2 * i + 1], tab[2 * i + 2], em, eb, ek1, ek2, g, al, lam, F)
    return xs, False


#: Length of one parameter direction of :func:`period_map_tangents`: the derivatives of the
#: eight coefficients (em, eb, ek1, ek2, g, al, lam, F) and of Omega.
N_DIRECTION = 9


@njit
def _dacc_dcoeffs(x, v, c, d):
    """Sum over the coefficients of (da/dcoeff_i) * d[i], a being linear in every coefficient."""
    v2 = v * v
    return (-v * (1.0 - v2) * d[0] - v2 * d[1] - x * v * d[2] - x * v2 * d[3] - x * d[4] - c * x * d[5]
            - x * x * x * d[6] + c * d[7])


@njit(cache=True, nogil=True)
def period_map_tangents(x, v, coeffs, Omega, n_steps, periods, radius, directions):
    """``periods`` forcing periods from (x, v) at t = 0 (mod T), differentiated exactly.

    The tangents are the forward-mode derivatives of the same RK4 stages as the state (so
    they are the exact derivatives of the discrete map, as in :func:`period_map`): two
    columns d/dx0, d/dv0 and one column per row of ``directions`` (float64, shape
    (k, :data:`N_DIRECTION`)): a parameter direction given as the derivatives of the eight
    coefficients (``coeffs`` order) and of Omega. Omega enters the discrete map only through
    the step h = 2*pi/(Omega*n_steps) (the stage forcings cos(pi*j/n_steps) do not depend on
    it), so d/dOmega is the derivative with respect to h times dh/dOmega = -h/Omega.

    Returns ``(x1, v1, tangents, strobe, xmin, xmax, escaped)``: the state after ``periods``
    periods; ``tangents`` (2, 2 + k): the monodromy matrix of the ``periods``-th iterate in
    columns 0-1 and d(x1, v1)/d(direction) in the others; ``strobe`` (periods, 2): the state
    at t = 0, T, ..., (periods-1)*T; ``xmin``, ``xmax``: the extremes of x over every step
    (the start included). After an escape everything but the state is NaN.
    """
    # UNROLLED RK4: the state's four stages spelled out beside its tangent directions' (a loop
    # over the directions, each stage sharing the state's Jacobian): the derivatives are then the
    # exact derivatives of these very stages
    em, eb, ek1, ek2, g, al, lam, F = (
        coeffs[0], coeffs[1], coeffs[2], coeffs[3], coeffs[4], coeffs[5], coeffs[6], coeffs[7]
    )
    k = directions.shape[0]
    m = 2 + k
    tab = forcing_table(n_steps)
    h = 2.0 * math.pi / Omega / n_steps
    h2 = 0.5 * h
    s6 = h / 6.0
    # per column: dh and the coefficient derivatives (zero for the two state columns)
    dh = np.zeros(m)
    dc = np.zeros((m, 8))
    for j in range(k):
        dh[2 + j] = -h / Omega * directions[j, 8]
        for i in range(8):
            dc[2 + j, i] = directions[j, i]
    tx = np.zeros(m)
    tv = np.zeros(m)
    tx[0] = 1.0
    tv[1] = 1.0
    k1x = np.empty(m)
    k1v = np.empty(m)
    k2x = np.empty(m)
    k2v = np.empty(m)
    k3x = np.empty(m)
    k3v = np.empty(m)
    k4x = np.empty(m)
    k4v = np.empty(m)
    tangents = np.full((2, m), np.nan)
    strobe = np.full((periods, 2), np.nan)
    if not _bounded(x, v, radius):
        return x, v, tangents, strobe, np.nan, np.nan, True
    xmin = x
    xmax = x
    for p in range(periods):
        strobe[p, 0] = x
        strobe[p, 1] = v
        for i in range(n_steps):
            c0, ch, c1 = tab[2 * i], tab[2 * i + 1], tab[2 * i + 2]
            # stage 1
            kx1 = v
            kv1 = acc(x, v, c0, em, eb, ek1, ek2, g, al, lam, F)
            jx = dadx(x, v, c0, em, eb, ek1, ek2, g, al, lam)
            jv = dadv(x, v, em, eb, ek1, ek2)
            for j in range(m):
                k1x[j] = tv[j]
                k1v[j] = jx * tx[j] + jv * tv[j]
            for j in range(2, m):
                k1v[j] += _dacc_dcoeffs(x, v, c0, dc[j])
            # stage 2
            x2, v2 = x + h2 * kx1, v + h2 * kv1
            kx2 = v2
            kv2 = acc(x2, v2, ch, em, eb, ek1, ek2, g, al, lam, F)
            jx = dadx(x2, v2, ch, em, eb, ek1, ek2, g, al, lam)
            jv = dadv(x2, v2, em, eb, ek1, ek2)
            for j in range(2):
                dx2 = tx[j] + h2 * k1x[j]
                dv2 = tv[j] + h2 * k1v[j]
                k2x[j] = dv2
                k2v[j] = jx * dx2 + jv * dv2
            for j in range(2, m):
                dx2 = tx[j] + 0.5 * dh[j] * kx1 + h2 * k1x[j]
                dv2 = tv[j] + 0.5 * dh[j] * kv1 + h2 * k1v[j]
                k2x[j] = dv2
                k2v[j] = jx * dx2 + jv * dv2 + _dacc_dcoeffs(x2, v2, ch, dc[j])
            # stage 3
            x3, v3 = x + h2 * kx2, v + h2 * kv2
            kx3 = v3
            kv3 = acc(x3, v3, ch, em, eb, ek1, ek2, g, al, lam, F)
            jx = dadx(x3, v3, ch, em, eb, ek1, ek2, g, al, lam)
            jv = dadv(x3, v3, em, eb, ek1, ek2)
            for j in range(2):
                dx3 = tx[j] + h2 * k2x[j]
                dv3 = tv[j] + h2 * k2v[j]
                k3x[j] = dv3
                k3v[j] = jx * dx3 + jv * dv3
            for j in range(2, m):
                dx3 = tx[j] + 0.5 * dh[j] * kx2 + h2 * k2x[j]
                dv3 = tv[j] + 0.5 * dh[j] * kv2 + h2 * k2v[j]
                k3x[j] = dv3
                k3v[j] = jx * dx3 + jv * dv3 + _dacc_dcoeffs(x3, v3, ch, dc[j])
            # stage 4
            x4, v4 = x + h * kx3, v + h * kv3
            kx4 = v4
            kv4 = acc(x4, v4, c1, em, eb, ek1, ek2, g, al, lam, F)
            jx = dadx(x4, v4, c1, em, eb, ek1, ek2, g, al, lam)
            jv = dadv(x4, v4, em, eb, ek1, ek2)
            for j in range(2):
                dx4 = tx[j] + h * k3x[j]
                dv4 = tv[j] + h * k3v[j]
                k4x[j] = dv4
                k4v[j] = jx * dx4 + jv * dv4
            for j in range(2, m):
                dx4 = tx[j] + dh[j] * kx3 + h * k3x[j]
                dv4 = tv[j] + dh[j] * kv3 + h * k3v[j]
                k4x[j] = dv4
                k4v[j] = jx * dx4 + jv * dv4 + _dacc_dcoeffs(x4, v4, c1, dc[j])
            sx = kx1 + 2.0 * kx2 + 2.0 * kx3 + kx4
            sv = kv1 + 2.0 * kv2 + 2.0 * kv3 + kv4
            for j in range(m):
                tx[j] += s6 * (k1x[j] + 2.0 * k2x[j] + 2.0 * k3x[j] + k4x[j])
                tv[j] += s6 * (k1v[j] + 2.0 * k2v[j] + 2.0 * k3v[j] + k4v[j])
            for j in range(2, m):
                tx[j] += dh[j] / 6.0 * sx
                tv[j] += dh[j] / 6.0 * sv
            x = x + s6 * sx
            v = v + s6 * sv
            if not _bounded(x, v, radius):
                return x, v, tangents, strobe, np.nan, np.nan, True
            if x < xmin:
                xmin = x
            if x > xmax:
                xmax = x
    for j in range(m):
        tangents[0, j] = tx[j]
        tangents[1, j] = tv[j]
    return x, v, tangents, strobe, xmin, xmax, False
