"""The lockstep RK4 step loops: N steps of every lane of a set, each step with its error estimate or without.

The step is h = T/N with an integer N per forcing period T = 2*pi/Omega, so the forcing phases
at the RK4 stage times, cos(pi*j/N) for j = 0..2N, repeat every period and are the same for
every Omega: one table serves every lane of a set. The loop over lanes has no branch and no
transcendental function, so LLVM vectorises it across lanes; escape, accuracy and non-finite
checks run after each run of steps, per lane, outside the loop (:mod:`.step_control`).

Each step keeps what the accuracy control reads after the run: the run's max|x| and max|v|
(the stability guard and the rate bound), the step's embedded error estimate as its excess over
the test (:func:`_excess`), and its last stage (first same as last: the next step's test). The
loops of a run that the rate bound alone decides keep only the first (``estimate`` False in
:func:`make_steps`). Each RK4 stage reads the model's coefficients from its own rows of the
buffer (:data:`.lanes.R_STAGES`).
"""

from __future__ import annotations

from numba import njit

from ._numba_setup import FASTMATH
from .lanes import R_AP, R_DSUM, R_EX, R_H, R_H6, R_HH, R_JAC, R_MV, R_MX, R_STAGES, R_U1, R_U2, R_V, R_W1, R_W2, R_X
from .rhs import acc, jac_v, jac_x

__all__ = ["make_steps"]


@njit(fastmath=FASTMATH | {"nnan"})
def _raise_to(a, m):
    """max(a, m) as the step loops keep a running maximum m (loaded from its row) and store it back.

    DESIGN CHOICE: ``m + 0.0``, not ``m``: LLVM turns "store a where a > m, else store back the m
    just loaded" into a conditional store, which the vectoriser emits as a masked store
    (vmaskmovpd); AMD's Zen cores run those microcoded, and they cost the plain step loop a third
    of its speed (issue 20, micro-benchmark: 182 -> 229 Msteps/s for the max|x|, max|v| tracking
    alone). With the sum the store is unconditional. It changes no value the control reads: the
    running maxima are >= 0 (or -inf for the excess, or NaN), and a -0.0 turned +0.0 is only ever
    compared with 0.

    DESIGN CHOICE: ``nnan`` on this function alone, so that the select is one ``vmaxpd``, not a
    compare, a blend and the sum (LLVM keeps the select's exact NaN order otherwise; issue 20,
    micro-benchmark: 217-221 -> 240-249 Msteps/s for the plain loop without the estimate). It
    changes no value the control reads either: where ``a`` or ``m`` is NaN the lane's state is
    NaN (NaN stays NaN through every later RK4 step), and :func:`.step_control._flag_pieces`
    flags a non-finite state whatever the maxima hold.
    """
    m = m + 0.0
    return a if a > m else m


@njit(fastmath=FASTMATH)
def _excess(h, K, xa, va, ax, av, a1, a4_prev, v4, vn, e_max):
    """The accuracy test of the step loops, branch-free: ``e_max`` raised to this step's excess.

    The error estimate of a step from y to y' is the difference between RK4 and its embedded
    third-order companion y + h(k1/6 + k2/3 + k3/3 + k5/6), k5 = f(t + h, y'): E = h/6 (k4 - k5),
    i.e. E_x = h/6 (v4 - v'), E_v = h/6 (a4 - a5) with (v4, a4) RK4's last stage and a5 = a(y').
    The step passes when h * max(|v4 - v'|, |a4 - a5|) <= K * max(|x'|, |v'|), K from
    :func:`.step_control.accuracy_constant`. The excess is the left side minus the right (> 0: failed).

    a5 is the next step's first stage a1 (first same as last), so step k tests its x part
    (``v4``, ``vn``, scale ``ax``, ``av`` = |x'|, |v'|) and step k - 1's v part (``a1`` against
    its ``a4_prev``, scale |x|, |v| of this step's start ``xa``, ``va``, which is its end): no
    extra evaluation of the equation. The v part of a run's last step is tested after the run
    (:func:`.step_control._flag_pieces`). At a run's first step ``a4_prev`` is NaN (:func:`.step_control.start_piece`), so
    its v part, which belongs to the run before, drops out of the maximum (NaN > d is false).

    DESIGN CHOICE: the NaN rather than a test of the step's index: the test was a branch in the
    vectorised loop (issue 20: with :func:`_raise_to`, 148 -> 188 Msteps/s for the whole control).
    """
    sn = ax if ax > av else av
    d = h * abs(v4 - vn) - K * sn
    aa = abs(xa)
    sa = abs(va)
    sa = aa if aa > sa else sa
    dv = h * abs(a1 - a4_prev) - K * sa
    d = dv if dv > d else d
    return _raise_to(d, e_max)


S1, S2, S3, S4 = R_STAGES


@njit(fastmath=FASTMATH)
def _acc_at(buf, r, l, x, v, c):
    """:func:`.rhs.acc` with lane l's coefficients read from rows r .. r + 7 of ``buf``."""
    return acc(x, v, c, buf[r, l], buf[r + 1, l], buf[r + 2, l], buf[r + 3, l], buf[r + 4, l], buf[r + 5, l],
               buf[r + 6, l], buf[r + 7, l])


@njit(fastmath=FASTMATH)
def _dadx_at(buf, r, l, x, v, c):
    """:func:`.rhs.dadx` with lane l's coefficients read from rows r + 2 .. r + 5 of ``buf`` and 3 lambda
    from its Jacobian row (:data:`.lanes.R_JAC`): the same value, bit for bit."""
    return jac_x(x, v, c, buf[r + 2, l], buf[r + 3, l], buf[r + 4, l], buf[r + 5, l], buf[R_JAC + 3, l])


@njit(fastmath=FASTMATH)
def _dadv_at(buf, r, l, x, v):
    """:func:`.rhs.dadv` with lane l's coefficients read from rows r .. r + 3 of ``buf`` and the
    products 3 eps*mu, 2 eps*beta, 2 eps*k2 from its Jacobian rows: the same value, bit for bit."""
    return jac_v(x, v, buf[r, l], buf[R_JAC, l], buf[R_JAC + 1, l], buf[r + 2, l], buf[R_JAC + 2, l])


def make_steps(width, estimate=True):
    """The RK4 step loops over ``width`` lanes (a compile-time constant: the loops vectorise
    with no scalar remainder when ``width`` is a multiple of the vector width): state only
    (`steps_plain`), with one tangent vector (`steps_t1`), with two and the divergence
    (`steps_t2`). Each advances N steps from entry ``c_off`` of the phase table ``ctab``, every
    lane's state, step sizes, extrema, excess and last stage read from and written to its rows of
    ``buf``, shape (:data:`.lanes.N_STEP_ROWS`, ``width``) (:mod:`.lanes`: R_X, R_V, the tangent
    rows, R_H, R_HH, R_H6, R_MX, R_MV, R_EX, R_AP); stage s of a step reads the coefficients from
    its rows ``R_STAGES[s]`` .. + 7 (:func:`.lanes.fill_step_rows`).

    DESIGN CHOICE: the buffer and an index into the phase table, not a view per row and a slice
    of the table: each view or slice is a reference-counted array, and numba's IR inlining takes
    and drops a reference for each array argument of an inlined call, two atomic operations per
    array per run of steps, one run per 16 steps of an estimated set (issue 20: with 11 arrays a
    call, NRT_incref and NRT_decref were 5 % of the plain benchmark's kernel time, perf). The
    rows are indexed the same way in the buffer either way, so the loops vectorise as before and
    compute the same bits.

    DESIGN CHOICE: the state-only loop reads each stage's own rows (no register spills, see
    :data:`.lanes.R_STAGES`); the tangent loops read stage 1's rows at every stage. With each
    stage's rows they ran slower (micro-benchmark, one tangent vector: 136-137 against 142-145
    Msteps/s: their acc, dadx and dadv then load the coefficients three times per stage), and
    their tangent vectors differed in the last bit (LLVM fused other multiply-adds once the
    stages' coefficients were distinct values).

    With ``estimate`` False (a compile-time constant too) the loops keep the run's max|x| and
    max|v| but neither the error estimate nor the last stage: ``ap`` and ``ex`` are left as they
    were. Those are the loops of a run that the rate bound alone can accept
    (:func:`.step_control.flag_pieces`); the state they compute is the same, bit for bit.

    DESIGN CHOICE: a factory, so the adaptive runner can step a set narrowed to its active
    lanes (:mod:`.adaptive_runner`) with the very code of the full-width loops, and the loops
    without the estimate are the same code with its two lines left out (issue 20: the estimate
    and its stores cost an easy trajectory about a fifth of its steps/s).
    """

    @njit(inline="always", fastmath=FASTMATH)
    def steps_plain(N, ctab, c_off, buf, K):
        # UNROLLED RK4: the four stages spelled out for the state and each tangent vector, not a
        # loop over stages or vectors: LLVM vectorises this body across the lanes only as
        # straight-line code with every temporary a scalar
        for k in range(N):
            c0 = ctab[c_off + 2 * k]
            c1 = ctab[c_off + 2 * k + 1]
            c2 = ctab[c_off + 2 * k + 2]
            for l in range(width):
                xa = buf[R_X, l]
                va = buf[R_V, l]
                h = buf[R_H, l]
                hh = buf[R_HH, l]
                h6 = buf[R_H6, l]
                a1 = _acc_at(buf, S1, l, xa, va, c0)
                x2 = xa + hh * va
                v2 = va + hh * a1
                a2 = _acc_at(buf, S2, l, x2, v2, c1)
                x3 = xa + hh * v2
                v3 = va + hh * a2
                a3 = _acc_at(buf, S3, l, x3, v3, c1)
                x4 = xa + h * v3
                v4 = va + h * a3
                a4 = _acc_at(buf, S4, l, x4, v4, c2)
                xn = xa + h6 * (va + 2.0 * v2 + 2.0 * v3 + v4)
                vn = va + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
                buf[R_X, l] = xn
                buf[R_V, l] = vn
                ax = abs(xn)
                av = abs(vn)
                buf[R_MX, l] = _raise_to(ax, buf[R_MX, l])
                buf[R_MV, l] = _raise_to(av, buf[R_MV, l])
                if estimate:
                    buf[R_EX, l] = _excess(h, K, xa, va, ax, av, a1, buf[R_AP, l], v4, vn, buf[R_EX, l])
                    buf[R_AP, l] = a4


    @njit(inline="always", fastmath=FASTMATH)
    def steps_t1(N, ctab, c_off, buf, K):
        # UNROLLED RK4: the four stages spelled out for the state and each tangent vector, not a
        # loop over stages or vectors: LLVM vectorises this body across the lanes only as
        # straight-line code with every temporary a scalar
        for k in range(N):
            c0 = ctab[c_off + 2 * k]
            c1 = ctab[c_off + 2 * k + 1]
            c2 = ctab[c_off + 2 * k + 2]
            for l in range(width):
                xa = buf[R_X, l]
                va = buf[R_V, l]
                ua = buf[R_U1, l]
                wa = buf[R_W1, l]
                h = buf[R_H, l]
                hh = buf[R_HH, l]
                h6 = buf[R_H6, l]
                a1 = _acc_at(buf, S1, l, xa, va, c0)
                b1 = (_dadx_at(buf, S1, l, xa, va, c0) * ua
                      + _dadv_at(buf, S1, l, xa, va) * wa)
                x2 = xa + hh * va
                v2 = va + hh * a1
                u2 = ua + hh * wa
                w2 = wa + hh * b1
                a2 = _acc_at(buf, S1, l, x2, v2, c1)
                b2 = (_dadx_at(buf, S1, l, x2, v2, c1) * u2
                      + _dadv_at(buf, S1, l, x2, v2) * w2)
                x3 = xa + hh * v2
                v3 = va + hh * a2
                u3 = ua + hh * w2
                w3 = wa + hh * b2
                a3 = _acc_at(buf, S1, l, x3, v3, c1)
                b3 = (_dadx_at(buf, S1, l, x3, v3, c1) * u3
                      + _dadv_at(buf, S1, l, x3, v3) * w3)
                x4 = xa + h * v3
                v4 = va + h * a3
                u4 = ua + h * w3
                w4 = wa + h * b3
                a4 = _acc_at(buf, S1, l, x4, v4, c2)
                b4 = (_dadx_at(buf, S1, l, x4, v4, c2) * u4
                      + _dadv_at(buf, S1, l, x4, v4) * w4)
                xn = xa + h6 * (va + 2.0 * v2 + 2.0 * v3 + v4)
                vn = va + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
                buf[R_X, l] = xn
                buf[R_V, l] = vn
                buf[R_U1, l] = ua + h6 * (wa + 2.0 * w2 + 2.0 * w3 + w4)
                buf[R_W1, l] = wa + h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
                ax = abs(xn)
                av = abs(vn)
                buf[R_MX, l] = _raise_to(ax, buf[R_MX, l])
                buf[R_MV, l] = _raise_to(av, buf[R_MV, l])
                if estimate:
                    buf[R_EX, l] = _excess(h, K, xa, va, ax, av, a1, buf[R_AP, l], v4, vn, buf[R_EX, l])
                    buf[R_AP, l] = a4


    @njit(inline="always", fastmath=FASTMATH)
    def steps_t2(N, ctab, c_off, buf, K):
        # UNROLLED RK4: the four stages spelled out for the state and each tangent vector, not a
        # loop over stages or vectors: LLVM vectorises this body across the lanes only as
        # straight-line code with every temporary a scalar
        for k in range(N):
            c0 = ctab[c_off + 2 * k]
            c1 = ctab[c_off + 2 * k + 1]
            c2 = ctab[c_off + 2 * k + 2]
            for l in range(width):
                xa = buf[R_X, l]
                va = buf[R_V, l]
                pa = buf[R_U1, l]
                qa = buf[R_W1, l]
                ra = buf[R_U2, l]
                sa = buf[R_W2, l]
                h = buf[R_H, l]
                hh = buf[R_HH, l]
                h6 = buf[R_H6, l]
                a1 = _acc_at(buf, S1, l, xa, va, c0)
                jx = _dadx_at(buf, S1, l, xa, va, c0)
                d1 = _dadv_at(buf, S1, l, xa, va)
                q1 = jx * pa + d1 * qa
                s1 = jx * ra + d1 * sa
                x2 = xa + hh * va
                v2 = va + hh * a1
                p2 = pa + hh * qa
                q2_ = qa + hh * q1
                r2 = ra + hh * sa
                s2_ = sa + hh * s1
                a2 = _acc_at(buf, S1, l, x2, v2, c1)
                jx = _dadx_at(buf, S1, l, x2, v2, c1)
                d2 = _dadv_at(buf, S1, l, x2, v2)
                q2 = jx * p2 + d2 * q2_
                s2 = jx * r2 + d2 * s2_
                x3 = xa + hh * v2
                v3 = va + hh * a2
                p3 = pa + hh * q2_
                q3_ = qa + hh * q2
                r3 = ra + hh * s2_
                s3_ = sa + hh * s2
                a3 = _acc_at(buf, S1, l, x3, v3, c1)
                jx = _dadx_at(buf, S1, l, x3, v3, c1)
                d3 = _dadv_at(buf, S1, l, x3, v3)
                q3 = jx * p3 + d3 * q3_
                s3 = jx * r3 + d3 * s3_
                x4 = xa + h * v3
                v4 = va + h * a3
                p4 = pa + h * q3_
                q4_ = qa + h * q3
                r4 = ra + h * s3_
                s4_ = sa + h * s3
                a4 = _acc_at(buf, S1, l, x4, v4, c2)
                jx = _dadx_at(buf, S1, l, x4, v4, c2)
                d4 = _dadv_at(buf, S1, l, x4, v4)
                q4 = jx * p4 + d4 * q4_
                s4 = jx * r4 + d4 * s4_
                xn = xa + h6 * (va + 2.0 * v2 + 2.0 * v3 + v4)
                vn = va + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
                buf[R_X, l] = xn
                buf[R_V, l] = vn
                buf[R_U1, l] = pa + h6 * (qa + 2.0 * q2_ + 2.0 * q3_ + q4_)
                buf[R_W1, l] = qa + h6 * (q1 + 2.0 * q2 + 2.0 * q3 + q4)
                buf[R_U2, l] = ra + h6 * (sa + 2.0 * s2_ + 2.0 * s3_ + s4_)
                buf[R_W2, l] = sa + h6 * (s1 + 2.0 * s2 + 2.0 * s3 + s4)
                buf[R_DSUM, l] += h6 * (d1 + 2.0 * d2 + 2.0 * d3 + d4)
                ax = abs(xn)
                av = abs(vn)
                buf[R_MX, l] = _raise_to(ax, buf[R_MX, l])
                buf[R_MV, l] = _raise_to(av, buf[R_MV, l])
                if estimate:
                    buf[R_EX, l] = _excess(h, K, xa, va, ax, av, a1, buf[R_AP, l], v4, vn, buf[R_EX, l])
                    buf[R_AP, l] = a4

    return steps_plain, steps_t1, steps_t2
