"""Lockstep RK4 integration of many trajectories: the hot loop of every scan.

Trajectories advance in blocks of :data:`LANES` lanes, structure of arrays, each lane with its
own coefficients, step and initial state. The step loop over lanes has no branch and no
transcendental function, so LLVM vectorises it across lanes:

* the step is h = T/N with an integer N per forcing period T = 2*pi/Omega, so the forcing
  phases at the RK4 stage times, cos(pi*j/N) for j = 0..2N, repeat every period and are
  the same for every Omega: one table serves every lane of a block;
* escape, accuracy and non-finite checks run after each run of steps (:data:`PIECE` steps, or
  a whole period), per lane, outside the loop.

Accuracy control (option ``step_control``), two kinds, one loop (`_run_block`, and
:mod:`.adaptive` through :func:`_end_piece`):

* ``step`` (the default, issue 17): a period runs as lockstep runs of :data:`PIECE` = 16 steps.
  Every step carries an error estimate, RK4 against its embedded third-order companion (first
  same as last: no extra evaluation; :func:`_excess`), and every run a stability guard (h times
  the rate bound of :func:`rhs.stiffness` over the run at most :data:`GUARD`). A lane whose
  run failed a step's test or the guard, left the escape radius or became non-finite has that
  run (not its period) recomputed from the run's saved start state: first in a narrow
  lockstep loop with every step of the run split in 2, then in 4 (:func:`_redo_lockstep`, the
  flagged lanes of a block 8 at a time), and where that still fails, alone, each step split
  into 1, 2, 4, ... sub-steps as its own estimate needs (:func:`_refine_piece`). So a period
  with one fast excursion is split only in the runs of the excursion. The test
  (:func:`accuracy_constant`) reads: the step's h*rate, as its estimate measures it, is at
  most ``accuracy``/8^(1/4); the factor is calibrated so that at the default ``accuracy`` this
  control is as accurate as the ``period`` control on the Fig. 15 workload
  (benchmarks/kernels.py).
* ``period`` (the control before issue 17, kept for comparison): during each period every lane
  records max|x| and max|v|; from them an upper bound of the local rate max(|da/dv|,
  sqrt|da/dx|) (:func:`rhs.stiffness`). A lane whose h*rate exceeded ``accuracy`` in a period,
  left the escape radius, or became non-finite, has the whole period recomputed alone with
  each step split by powers of two until the bound holds at every sub-step
  (:func:`_refine_period`).

Either way the stroboscopic grid is unchanged (splits are powers of two of h = T/N), and a
lane's control decides from its own values only. That is how an orbit that passes |v| = 1e4
and comes back (the paper's Fig. 9 parameters) is followed instead of being turned into a
spurious escape or a spurious "chaotic" bounded orbit.

What the outputs mean under either control: ``refinement`` (per trajectory) is the largest
split of an accepted sub-step anywhere in its run (1: every step passed at the coarse step);
under ``step`` it says how finely the hardest run of 16 steps was taken, not that whole
periods were (``period`` split the steps of a flagged period as its bound asked, so the same
orbit reads higher there: 16-32 against 2-8 at Fig. 15). ``limited`` is set where a step failed its test
even at ``max_refinement``. The half-step resolution check (:mod:`.scan`) halves every step:
the coarse step (N doubled) and, under ``step``, every refined sub-step too (``accuracy``
halved with it, so each step's test asks for half its h*rate); under ``period`` only the
coarse step halves and the bound is unchanged, as before issue 17.

Lane independence. Every lane runs the same vector code (the block length is a compile-time
constant divisible by the vector width, so there is no scalar remainder); a short block is
padded with copies of its last trajectory. A trajectory's result therefore does not depend on
its batch or its neighbours, bit for bit.

DESIGN CHOICE: ``fastmath={"contract"}`` lets LLVM fuse multiply-adds (as gcc -O3 does for the
C reference) but allows no reassociation, so results stay deterministic.

DESIGN CHOICE: the entry point (`_run_group`) releases the GIL (``nogil=True``; it touches no
Python object). Compiled code never hands the GIL over on its own, so a dask worker whose
compute thread held it for a whole step group (up to a second) could not answer its scheduler
or a client meanwhile: the service's fetch of a finished task's record waited 0.1-0.5 s for
the worker's *next* kernel call to return, and a chunk whose check tasks were done started
that much later while a worker sat idle (benchmarks/scaling.py timelines; record fetch
0.16-0.52 s before, 5-16 ms after). It also lets callers run kernels in threads in parallel.
See https://numba.readthedocs.io/en/stable/user/jit.html#nogil
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from . import _numba_setup  # noqa: F401  (vector width; must run before the first compile)
from .rhs import acc, dadv, dadx, stiffness

__all__ = ["LANES", "integrate_groups"]

#: Trajectories per lockstep block.
LANES = 64
FASTMATH = {"contract"}
#: Finest step split whose forcing phases come from a table (see `_refine_period`).
FINE = 8

# Status codes of the per-lane refinement.
_OK = 0
_ESCAPED = 1

#: Rows of `_run_block`'s per-lane buffer.
_N_LANE_ROWS = 36
#: Coarse steps per lockstep run: the accuracy control recomputes a flagged lane's run, not its period.
#: DESIGN CHOICE: 16 of Fig. 15's 112 steps per period; runs of 8 or 4 cost the same there
#: (3.25, 3.37 ms against 3.19 ms per bounded point, flagged runs then recomputed alone), since
#: the steps of an excursion fail together, and each run costs a flag pass.
PIECE = 16
#: Stability guard of the step test: a (sub-)step with h * rhs.stiffness above this is split.
#: DESIGN CHOICE: below RK4's stability limit (2.8 on the real axis) with margin, so that no
#: step outside RK4's stability region is accepted on its estimate alone; accuracy is the
#: estimate's to decide.
GUARD = 1.7


@njit(fastmath=FASTMATH)
def _raise_to(a, m):
    """max(a, m) as the step loops keep a running maximum m (loaded from its row) and store it back.

    DESIGN CHOICE: ``m + 0.0``, not ``m``: LLVM turns "store a where a > m, else store back the m
    just loaded" into a conditional store, which the vectoriser emits as a masked store
    (vmaskmovpd); AMD's Zen cores run those microcoded, and they cost the plain step loop a third
    of its speed (issue 20, micro-benchmark: 182 -> 229 Msteps/s for the max|x|, max|v| tracking
    alone). With the sum the store is unconditional. It changes no value the control reads: the
    running maxima are >= 0 (or -inf for the excess, or NaN), and a -0.0 turned +0.0 is only ever
    compared with 0.
    """
    return a if a > m else m + 0.0


@njit(fastmath=FASTMATH)
def _excess(h, K, xa, va, ax, av, a1, a4_prev, v4, vn, e_max):
    """The accuracy test of the step loops, branch-free: ``e_max`` raised to this step's excess.

    The error estimate of a step from y to y' is the difference between RK4 and its embedded
    third-order companion y + h(k1/6 + k2/3 + k3/3 + k5/6), k5 = f(t + h, y'): E = h/6 (k4 - k5),
    i.e. E_x = h/6 (v4 - v'), E_v = h/6 (a4 - a5) with (v4, a4) RK4's last stage and a5 = a(y').
    The step passes when h * max(|v4 - v'|, |a4 - a5|) <= K * max(|x'|, |v'|), K from
    :func:`accuracy_constant`. The excess is the left side minus the right (> 0: failed).

    a5 is the next step's first stage a1 (first same as last), so step k tests its x part
    (``v4``, ``vn``, scale ``ax``, ``av`` = |x'|, |v'|) and step k - 1's v part (``a1`` against
    its ``a4_prev``, scale |x|, |v| of this step's start ``xa``, ``va``, which is its end): no
    extra evaluation of the equation. The v part of a run's last step is tested after the run
    (:func:`_flag_pieces`). At a run's first step ``a4_prev`` is NaN (:func:`_start_piece`), so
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


def _make_steps(width):
    """The RK4 step loops over ``width`` lanes (a compile-time constant: the loops vectorise
    with no scalar remainder when ``width`` is a multiple of the vector width): state only
    (`steps_plain`), with one tangent vector (`steps_t1`), with two and the divergence
    (`steps_t2`). Each advances N steps from the phase table ``ctab``.

    DESIGN CHOICE: a factory, so the adaptive runner can step a set narrowed to its active
    lanes (:mod:`.adaptive`) with the very code of the full-width loops.
    """

    @njit(inline="always", fastmath=FASTMATH)
    def steps_plain(N, ctab, x, v, mx, mv, ap, ex, K, em, eb, ek1, ek2, g, al, lam, F, hv, hhv, h6v):
        # UNROLLED RK4: the four stages spelled out for the state and each tangent vector, not a
        # loop over stages or vectors: LLVM vectorises this body across the lanes only as
        # straight-line code with every temporary a scalar
        for k in range(N):
            c0 = ctab[2 * k]
            c1 = ctab[2 * k + 1]
            c2 = ctab[2 * k + 2]
            for l in range(width):
                xa = x[l]
                va = v[l]
                h = hv[l]
                hh = hhv[l]
                h6 = h6v[l]
                a1 = acc(xa, va, c0, em[l], eb[l], ek1[l], ek2[l], g[l], al[l], lam[l], F[l])
                x2 = xa + hh * va
                v2 = va + hh * a1
                a2 = acc(x2, v2, c1, em[l], eb[l], ek1[l], ek2[l], g[l], al[l], lam[l], F[l])
                x3 = xa + hh * v2
                v3 = va + hh * a2
                a3 = acc(x3, v3, c1, em[l], eb[l], ek1[l], ek2[l], g[l], al[l], lam[l], F[l])
                x4 = xa + h * v3
                v4 = va + h * a3
                a4 = acc(x4, v4, c2, em[l], eb[l], ek1[l], ek2[l], g[l], al[l], lam[l], F[l])
                xn = xa + h6 * (va + 2.0 * v2 + 2.0 * v3 + v4)
                vn = va + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
                x[l] = xn
                v[l] = vn
                ax = abs(xn)
                av = abs(vn)
                mx[l] = _raise_to(ax, mx[l])
                mv[l] = _raise_to(av, mv[l])
                ex[l] = _excess(h, K, xa, va, ax, av, a1, ap[l], v4, vn, ex[l])
                ap[l] = a4


    @njit(inline="always", fastmath=FASTMATH)
    def steps_t1(N, ctab, x, v, u, w, mx, mv, ap, ex, K, em, eb, ek1, ek2, g, al, lam, F, hv, hhv, h6v):
        # UNROLLED RK4: the four stages spelled out for the state and each tangent vector, not a
        # loop over stages or vectors: LLVM vectorises this body across the lanes only as
        # straight-line code with every temporary a scalar
        for k in range(N):
            c0 = ctab[2 * k]
            c1 = ctab[2 * k + 1]
            c2 = ctab[2 * k + 2]
            for l in range(width):
                xa = x[l]
                va = v[l]
                ua = u[l]
                wa = w[l]
                h = hv[l]
                hh = hhv[l]
                h6 = h6v[l]
                e_m = em[l]
                e_b = eb[l]
                e_1 = ek1[l]
                e_2 = ek2[l]
                gl = g[l]
                all_ = al[l]
                lm = lam[l]
                a1 = acc(xa, va, c0, e_m, e_b, e_1, e_2, gl, all_, lm, F[l])
                b1 = dadx(xa, va, c0, e_m, e_b, e_1, e_2, gl, all_, lm) * ua + dadv(xa, va, e_m, e_b, e_1, e_2) * wa
                x2 = xa + hh * va
                v2 = va + hh * a1
                u2 = ua + hh * wa
                w2 = wa + hh * b1
                a2 = acc(x2, v2, c1, e_m, e_b, e_1, e_2, gl, all_, lm, F[l])
                b2 = dadx(x2, v2, c1, e_m, e_b, e_1, e_2, gl, all_, lm) * u2 + dadv(x2, v2, e_m, e_b, e_1, e_2) * w2
                x3 = xa + hh * v2
                v3 = va + hh * a2
                u3 = ua + hh * w2
                w3 = wa + hh * b2
                a3 = acc(x3, v3, c1, e_m, e_b, e_1, e_2, gl, all_, lm, F[l])
                b3 = dadx(x3, v3, c1, e_m, e_b, e_1, e_2, gl, all_, lm) * u3 + dadv(x3, v3, e_m, e_b, e_1, e_2) * w3
                x4 = xa + h * v3
                v4 = va + h * a3
                u4 = ua + h * w3
                w4 = wa + h * b3
                a4 = acc(x4, v4, c2, e_m, e_b, e_1, e_2, gl, all_, lm, F[l])
                b4 = dadx(x4, v4, c2, e_m, e_b, e_1, e_2, gl, all_, lm) * u4 + dadv(x4, v4, e_m, e_b, e_1, e_2) * w4
                xn = xa + h6 * (va + 2.0 * v2 + 2.0 * v3 + v4)
                vn = va + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
                x[l] = xn
                v[l] = vn
                u[l] = ua + h6 * (wa + 2.0 * w2 + 2.0 * w3 + w4)
                w[l] = wa + h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
                ax = abs(xn)
                av = abs(vn)
                mx[l] = _raise_to(ax, mx[l])
                mv[l] = _raise_to(av, mv[l])
                ex[l] = _excess(h, K, xa, va, ax, av, a1, ap[l], v4, vn, ex[l])
                ap[l] = a4


    @njit(inline="always", fastmath=FASTMATH)
    def steps_t2(N, ctab, x, v, u1, w1, u2, w2, dsum, mx, mv, ap, ex, K, em, eb, ek1, ek2, g, al, lam, F, hv, hhv,
                 h6v):
        # UNROLLED RK4: the four stages spelled out for the state and each tangent vector, not a
        # loop over stages or vectors: LLVM vectorises this body across the lanes only as
        # straight-line code with every temporary a scalar
        for k in range(N):
            c0 = ctab[2 * k]
            c1 = ctab[2 * k + 1]
            c2 = ctab[2 * k + 2]
            for l in range(width):
                xa = x[l]
                va = v[l]
                pa = u1[l]
                qa = w1[l]
                ra = u2[l]
                sa = w2[l]
                h = hv[l]
                hh = hhv[l]
                h6 = h6v[l]
                e_m = em[l]
                e_b = eb[l]
                e_1 = ek1[l]
                e_2 = ek2[l]
                gl = g[l]
                all_ = al[l]
                lm = lam[l]
                a1 = acc(xa, va, c0, e_m, e_b, e_1, e_2, gl, all_, lm, F[l])
                jx = dadx(xa, va, c0, e_m, e_b, e_1, e_2, gl, all_, lm)
                d1 = dadv(xa, va, e_m, e_b, e_1, e_2)
                q1 = jx * pa + d1 * qa
                s1 = jx * ra + d1 * sa
                x2 = xa + hh * va
                v2 = va + hh * a1
                p2 = pa + hh * qa
                q2_ = qa + hh * q1
                r2 = ra + hh * sa
                s2_ = sa + hh * s1
                a2 = acc(x2, v2, c1, e_m, e_b, e_1, e_2, gl, all_, lm, F[l])
                jx = dadx(x2, v2, c1, e_m, e_b, e_1, e_2, gl, all_, lm)
                d2 = dadv(x2, v2, e_m, e_b, e_1, e_2)
                q2 = jx * p2 + d2 * q2_
                s2 = jx * r2 + d2 * s2_
                x3 = xa + hh * v2
                v3 = va + hh * a2
                p3 = pa + hh * q2_
                q3_ = qa + hh * q2
                r3 = ra + hh * s2_
                s3_ = sa + hh * s2
                a3 = acc(x3, v3, c1, e_m, e_b, e_1, e_2, gl, all_, lm, F[l])
                jx = dadx(x3, v3, c1, e_m, e_b, e_1, e_2, gl, all_, lm)
                d3 = dadv(x3, v3, e_m, e_b, e_1, e_2)
                q3 = jx * p3 + d3 * q3_
                s3 = jx * r3 + d3 * s3_
                x4 = xa + h * v3
                v4 = va + h * a3
                p4 = pa + h * q3_
                q4_ = qa + h * q3
                r4 = ra + h * s3_
                s4_ = sa + h * s3
                a4 = acc(x4, v4, c2, e_m, e_b, e_1, e_2, gl, all_, lm, F[l])
                jx = dadx(x4, v4, c2, e_m, e_b, e_1, e_2, gl, all_, lm)
                d4 = dadv(x4, v4, e_m, e_b, e_1, e_2)
                q4 = jx * p4 + d4 * q4_
                s4 = jx * r4 + d4 * s4_
                xn = xa + h6 * (va + 2.0 * v2 + 2.0 * v3 + v4)
                vn = va + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
                x[l] = xn
                v[l] = vn
                u1[l] = pa + h6 * (qa + 2.0 * q2_ + 2.0 * q3_ + q4_)
                w1[l] = qa + h6 * (q1 + 2.0 * q2 + 2.0 * q3 + q4)
                u2[l] = ra + h6 * (sa + 2.0 * s2_ + 2.0 * s3_ + s4_)
                w2[l] = sa + h6 * (s1 + 2.0 * s2 + 2.0 * s3 + s4)
                dsum[l] += h6 * (d1 + 2.0 * d2 + 2.0 * d3 + d4)
                ax = abs(xn)
                av = abs(vn)
                mx[l] = _raise_to(ax, mx[l])
                mv[l] = _raise_to(av, mv[l])
                ex[l] = _excess(h, K, xa, va, ax, av, a1, ap[l], v4, vn, ex[l])
                ap[l] = a4

    return steps_plain, steps_t1, steps_t2


_steps_plain, _steps_t1, _steps_t2 = _make_steps(LANES)

#: Lockstep width of the recomputation of flagged runs (:func:`_redo_lockstep`).
REDO_WIDTH = 8
#: Largest uniform split at which flagged runs are recomputed in lockstep before a lane's run is
#: recomputed alone (:func:`_refine_piece`).
REDO_SPLIT = 4
_redo_plain, _redo_t1, _redo_t2 = _make_steps(REDO_WIDTH)


@njit(cache=True, fastmath=FASTMATH)
def _refine_piece(s, co, h, N, j0, j1, ntan, K, max_refine, radius, fine_tab):
    """Recompute coarse steps ``j0 .. j1 - 1`` of a period for one lane, each step split as its
    error estimate needs.

    ``s`` holds the lane's state at the start of step j0: x, v, u1, w1, u2, w2, dsum (updated in
    place). ``co`` its 8 coefficients; ``h`` the coarse step; ``N`` coarse steps per period;
    ``ntan`` tangent vectors (0, 1, 2); ``K`` the accuracy constant; ``fine_tab[q] =
    cos(pi*q/(FINE*N))`` serves the forcing phases of splits up to m = FINE without a
    transcendental call.

    A coarse step is taken as m = 1, 2, 4, ... sub-steps of h/m (m a power of two, at most
    ``max_refine``). A sub-step is accepted when it passes the test of the step loops
    (:func:`_excess`: h/m * max(|v4 - v'|, |a4 - a5|) <= K * max(|x'|, |v'|)) and the stability
    guard (h/m times :func:`rhs.stiffness` at its start at most :data:`GUARD`). A failed sub-step
    is taken again (its first stage is kept) at the split its estimate asks for: the estimate
    scales with the fourth power of the step, so m grows by the power of two above
    (excess ratio)^(1/4). After an accepted sub-step m halves where the doubled sub-step would
    pass with a factor 2 to spare (16 times the estimate) and a sub-step boundary of the coarser
    split is reached. So only the sub-steps of the excursion are split, each as finely as it
    needs, and the rest of the run stays at the coarse step.

    Returns (status, largest split of an accepted sub-step, time into the period at escape,
    limited): ``limited`` is True when a sub-step failed the test even at the largest split and
    the lane did not escape in this run.
    """
    # UNROLLED RK4: as in the lockstep step loops, stages and tangent vectors spelled out (scalar
    # code of one lane; a loop over two tangent vectors would cost the tuple of its state in memory)
    em, eb, ek1, ek2, g, al, lam, F = co[0], co[1], co[2], co[3], co[4], co[5], co[6], co[7]
    x, v, p, q, r, sv, ds = s[0], s[1], s[2], s[3], s[4], s[5], s[6]
    cap = 1  # splits stay powers of two (the phase tables rely on it), at most max_refine
    while cap * 2 <= max_refine:
        cap *= 2
    m = 1
    m_used = 1
    limited = False
    c0 = fine_tab[2 * j0 * FINE]
    a1 = acc(x, v, c0, em, eb, ek1, ek2, g, al, lam, F)
    j = j0
    while j < j1:
        # `pos` counts the coarse step's progress in units of h/cap, so the split can change
        # in the middle of the step (a sub-step boundary at split m is one at 2m)
        pos = 0
        while pos < cap:
            hs = h / m
            u = cap // m
            qq = 2 * (j * m + pos // u)  # this sub-step's start phase index at split m
            if m <= FINE:
                stride = FINE // m
                c1 = fine_tab[(qq + 1) * stride]
                c2 = fine_tab[(qq + 2) * stride]
            else:
                nsub = N * m
                c1 = math.cos(math.pi * (qq + 1) / nsub)
                c2 = math.cos(math.pi * (qq + 2) / nsub)
            hh = 0.5 * hs
            x2 = x + hh * v
            v2 = v + hh * a1
            a2 = acc(x2, v2, c1, em, eb, ek1, ek2, g, al, lam, F)
            x3 = x + hh * v2
            v3 = v + hh * a2
            a3 = acc(x3, v3, c1, em, eb, ek1, ek2, g, al, lam, F)
            x4 = x + hs * v3
            v4 = v + hs * a3
            a4 = acc(x4, v4, c2, em, eb, ek1, ek2, g, al, lam, F)
            h6 = hs / 6.0
            xn = x + h6 * (v + 2.0 * v2 + 2.0 * v3 + v4)
            vn = v + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            a5 = acc(xn, vn, c2, em, eb, ek1, ek2, g, al, lam, F)
            est = hs * max(abs(v4 - vn), abs(a4 - a5))
            tol = K * max(abs(xn), abs(vn))
            sig = hs * stiffness(abs(x), abs(v), em, eb, ek1, ek2, g, al, lam)
            if not (est <= tol and sig <= GUARD):
                if m < cap:
                    # the split the estimate (fourth power of the step) and the guard ask for
                    need = 2.0 * m
                    if tol > 0.0 and est == est:
                        need = max(need, 1.1 * m * math.sqrt(math.sqrt(est / tol)))
                    if sig == sig:
                        need = max(need, m * sig / GUARD)
                    m_next = 2 * m
                    while m_next < need and m_next < cap:
                        m_next *= 2
                    m = m_next
                    continue
                limited = True
            if m > m_used:
                m_used = m
            if ntan > 0:
                jx1 = dadx(x, v, c0, em, eb, ek1, ek2, g, al, lam)
                d1 = dadv(x, v, em, eb, ek1, ek2)
                jx2 = dadx(x2, v2, c1, em, eb, ek1, ek2, g, al, lam)
                d2 = dadv(x2, v2, em, eb, ek1, ek2)
                jx3 = dadx(x3, v3, c1, em, eb, ek1, ek2, g, al, lam)
                d3 = dadv(x3, v3, em, eb, ek1, ek2)
                jx4 = dadx(x4, v4, c2, em, eb, ek1, ek2, g, al, lam)
                d4 = dadv(x4, v4, em, eb, ek1, ek2)
                # first tangent vector (p, q)
                k1u = q
                k1w = jx1 * p + d1 * q
                k2u = q + hh * k1w
                k2w = jx2 * (p + hh * k1u) + d2 * k2u
                k3u = q + hh * k2w
                k3w = jx3 * (p + hh * k2u) + d3 * k3u
                k4u = q + hs * k3w
                k4w = jx4 * (p + hs * k3u) + d4 * k4u
                p = p + h6 * (k1u + 2.0 * k2u + 2.0 * k3u + k4u)
                q = q + h6 * (k1w + 2.0 * k2w + 2.0 * k3w + k4w)
                if ntan > 1:
                    k1u = sv
                    k1w = jx1 * r + d1 * sv
                    k2u = sv + hh * k1w
                    k2w = jx2 * (r + hh * k1u) + d2 * k2u
                    k3u = sv + hh * k2w
                    k3w = jx3 * (r + hh * k2u) + d3 * k3u
                    k4u = sv + hs * k3w
                    k4w = jx4 * (r + hs * k3u) + d4 * k4u
                    r = r + h6 * (k1u + 2.0 * k2u + 2.0 * k3u + k4u)
                    sv = sv + h6 * (k1w + 2.0 * k2w + 2.0 * k3w + k4w)
                    ds += h6 * (d1 + 2.0 * d2 + 2.0 * d3 + d4)
            x = xn
            v = vn
            a1 = a5  # first same as last: the next sub-step starts where this one's k5 was taken
            c0 = c2
            if not (abs(x) <= radius and abs(v) <= radius):
                # DESIGN CHOICE: no step resolves a finite-time blow-up all the way to the escape
                # radius, and none needs to: `limited` reports only excursions that came back.
                s[0], s[1], s[2], s[3], s[4], s[5], s[6] = x, v, p, q, r, sv, ds
                return _ESCAPED, m_used, (j + (pos + u) / cap) * h, False
            pos += u
            if m > 1 and pos % (2 * u) == 0 and 16.0 * est <= 0.5 * tol and 2.0 * sig <= GUARD:
                m //= 2
        j += 1
    s[0], s[1], s[2], s[3], s[4], s[5], s[6] = x, v, p, q, r, sv, ds
    return _OK, m_used, np.nan, limited


@njit(cache=True, fastmath=FASTMATH)
def _refine_period(s, co, h, N, j0, j1, ntan, accuracy, max_refine, radius, fine_tab):
    """Control ``period`` (the control before issue 17): recompute coarse steps ``j0 .. j1 - 1``
    (the whole period, or up to a dense output point) of one lane, each coarse step split as
    finely as the rate bound needs.

    ``s`` holds the lane's state at the start of step j0: x, v, u1, w1, u2, w2, dsum (updated in
    place). ``co`` its 8 coefficients; ``h`` the coarse step; ``N`` coarse steps per period;
    ``ntan`` tangent vectors (0, 1, 2); ``fine_tab[q] = cos(pi*q/(FINE*N))`` serves the forcing
    phases of splits up to m = FINE without a transcendental call. Coarse step j is split into
    m = 1, 2, 4, ... sub-steps; before each sub-step, if h/m * rate exceeds ``accuracy``, m grows
    to the power of two the rate asks for (the sub-steps already taken stand: each met the
    bound), and after each coarse step m halves. So the work follows the excursion: a
    finite-time blow-up from |v| ~ 1e2 to the escape radius costs a few dozen sub-steps, not a
    coarse step at the finest split (restarting the step at the split its last sub-step needed
    cost ~4000 sub-steps per escape: a tenth of a scan where a few percent of orbits escape).

    Returns (status, largest refinement used, time into the period at escape, limited):
    ``limited`` is True when the bound could not be met even at ``max_refine`` and the lane
    did not escape in this period.
    """
    # UNROLLED RK4: as in the lockstep step loops, stages and tangent vectors spelled out (scalar
    # code of one lane; a loop over two tangent vectors would cost the tuple of its state in memory)
    em, eb, ek1, ek2, g, al, lam, F = co[0], co[1], co[2], co[3], co[4], co[5], co[6], co[7]
    x, v, p, q, r, sv, ds = s[0], s[1], s[2], s[3], s[4], s[5], s[6]
    m = 1
    m_used = 1
    cap = 1  # splits stay powers of two (the phase tables rely on it), at most max_refine
    while cap * 2 <= max_refine:
        cap *= 2
    limited = False
    j = j0
    while j < j1:
        # sub-steps of h/m; `pos` counts the coarse step's progress in units of h/cap, so the
        # split can grow in the middle of the step (a sub-step boundary at split m is one at 2m)
        pos = 0
        c2 = 1.0
        have_c2 = False
        while pos < cap:
            hs = h / m
            sig = hs * stiffness(abs(x), abs(v), em, eb, ek1, ek2, g, al, lam)
            if not (sig <= accuracy):
                if m < cap:
                    # the split this rate needs, with headroom for its growth: skip doublings
                    need = 2.0 * m * sig / accuracy if sig == sig else 2.0 * m
                    m_next = 2 * m
                    while m_next < need and m_next < cap:
                        m_next *= 2
                    m = m_next
                    have_c2 = False
                    continue
                limited = True
            if m > m_used:
                m_used = m
            hh = 0.5 * hs
            h6 = hs / 6.0
            u = cap // m
            i = pos // u  # this sub-step's index at split m
            qq = 2 * (j * m + i)
            if m <= FINE:
                stride = FINE // m
                c0 = fine_tab[qq * stride]
                c1 = fine_tab[(qq + 1) * stride]
                c2 = fine_tab[(qq + 2) * stride]
            else:
                nsub = N * m
                # a sub-step's last stage phase is the next one's first (same argument, same bits)
                c0 = c2 if have_c2 else math.cos(math.pi * qq / nsub)
                c1 = math.cos(math.pi * (qq + 1) / nsub)
                c2 = math.cos(math.pi * (qq + 2) / nsub)
            have_c2 = m > FINE
            a1 = acc(x, v, c0, em, eb, ek1, ek2, g, al, lam, F)
            x2 = x + hh * v
            v2 = v + hh * a1
            a2 = acc(x2, v2, c1, em, eb, ek1, ek2, g, al, lam, F)
            x3 = x + hh * v2
            v3 = v + hh * a2
            a3 = acc(x3, v3, c1, em, eb, ek1, ek2, g, al, lam, F)
            x4 = x + hs * v3
            v4 = v + hs * a3
            a4 = acc(x4, v4, c2, em, eb, ek1, ek2, g, al, lam, F)
            if ntan > 0:
                jx1 = dadx(x, v, c0, em, eb, ek1, ek2, g, al, lam)
                d1 = dadv(x, v, em, eb, ek1, ek2)
                jx2 = dadx(x2, v2, c1, em, eb, ek1, ek2, g, al, lam)
                d2 = dadv(x2, v2, em, eb, ek1, ek2)
                jx3 = dadx(x3, v3, c1, em, eb, ek1, ek2, g, al, lam)
                d3 = dadv(x3, v3, em, eb, ek1, ek2)
                jx4 = dadx(x4, v4, c2, em, eb, ek1, ek2, g, al, lam)
                d4 = dadv(x4, v4, em, eb, ek1, ek2)
                # first tangent vector (p, q)
                k1u = q
                k1w = jx1 * p + d1 * q
                k2u = q + hh * k1w
                k2w = jx2 * (p + hh * k1u) + d2 * k2u
                k3u = q + hh * k2w
                k3w = jx3 * (p + hh * k2u) + d3 * k3u
                k4u = q + hs * k3w
                k4w = jx4 * (p + hs * k3u) + d4 * k4u
                p = p + h6 * (k1u + 2.0 * k2u + 2.0 * k3u + k4u)
                q = q + h6 * (k1w + 2.0 * k2w + 2.0 * k3w + k4w)
                if ntan > 1:
                    k1u = sv
                    k1w = jx1 * r + d1 * sv
                    k2u = sv + hh * k1w
                    k2w = jx2 * (r + hh * k1u) + d2 * k2u
                    k3u = sv + hh * k2w
                    k3w = jx3 * (r + hh * k2u) + d3 * k3u
                    k4u = sv + hs * k3w
                    k4w = jx4 * (r + hs * k3u) + d4 * k4u
                    r = r + h6 * (k1u + 2.0 * k2u + 2.0 * k3u + k4u)
                    sv = sv + h6 * (k1w + 2.0 * k2w + 2.0 * k3w + k4w)
                    ds += h6 * (d1 + 2.0 * d2 + 2.0 * d3 + d4)
            x = x + h6 * (v + 2.0 * v2 + 2.0 * v3 + v4)
            v = v + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            if not (abs(x) <= radius and abs(v) <= radius):
                # DESIGN CHOICE: no step resolves a finite-time blow-up all the way to the escape
                # radius, and none needs to: `limited` reports only excursions that came back.
                s[0], s[1], s[2], s[3], s[4], s[5], s[6] = x, v, p, q, r, sv, ds
                return _ESCAPED, max(m, m_used), (j + (pos + u) / cap) * h, False
            pos += u
        j += 1
        if m > 1:
            m //= 2  # try a coarser split on the next step: excursions are brief
    s[0], s[1], s[2], s[3], s[4], s[5], s[6] = x, v, p, q, r, sv, ds
    return _OK, m_used, np.nan, limited


# Rows of a lane buffer (`_run_block` and :mod:`.adaptive` share the layout of rows 0-33).
R_X, R_V, R_U1, R_W1, R_U2, R_W2, R_DSUM, R_MX, R_MV = 0, 1, 2, 3, 4, 5, 6, 7, 8
R_EM, R_EB, R_EK1, R_EK2, R_G, R_AL, R_LAM, R_F = 9, 10, 11, 12, 13, 14, 15, 16
R_H, R_HH, R_H6, R_T = 17, 18, 19, 20
R_SX, R_SV, R_SU1, R_SW1, R_SU2, R_SW2, R_SDS, R_FLAG = 23, 24, 25, 26, 27, 28, 29, 30
# the last step's a4 (first same as last), the run's largest excess (:func:`_excess`), the
# time into the period of an escape in this period (NaN: none)
R_AP, R_EX, R_TIN = 31, 32, 33


#: Calibration of the step test (:func:`accuracy_constant`).
STEP_TEST_FACTOR = 8.0


def accuracy_constant(accuracy: float) -> float:
    """K = accuracy^4 / (12 * STEP_TEST_FACTOR) of the step test
    h * max(|v4 - v'|, |a4 - a5|) <= K * max(|x'|, |v'|).

    For y' = rate*y the embedded estimate is |E| = |y| (h*rate)^4 / 72 to leading order and the
    left side is 6|E|, so the test reads: the step's h*rate, as its own error estimate measures
    it, is at most accuracy / STEP_TEST_FACTOR^(1/4) (accuracy / 1.68).

    CALIBRATION: ``period`` bounds h*rate from above over a whole period, so at one ``accuracy``
    it is the stricter of the two. Measured on the Fig. 15 workload (strobe error after 5
    periods against DOP853, median over 60-100 points) with flagged runs recomputed alone: with
    factor 1 the step control's errors were ~6x the period control's (5.9e-4 against 9.2e-5);
    with 8 they matched (7.7e-5 against 7.6e-5; 32: 2.0e-4, 128: 5.5e-5). Recomputing flagged
    runs at uniform splits first (:func:`_redo_lockstep`) made the step control more accurate
    still at factor 8 (2.9e-5 against 6.6e-5; 90th percentile 2.5e-4 against 1.6e-3:
    benchmarks/kernels.py), and the factor was kept: as accurate, not tuned to the edge."""
    return float(accuracy) ** 4 / (12.0 * STEP_TEST_FACTOR)


@njit
def _park(lane, l):
    # a parked lane rests at 0 with no forcing: it stays exactly 0, finite and cheap
    for r in range(R_EM, R_F + 1):
        lane[r, l] = 0.0
    lane[R_X, l] = 0.0
    lane[R_V, l] = 0.0
    lane[R_U1, l] = 1.0
    lane[R_W1, l] = 0.0
    lane[R_U2, l] = 0.0
    lane[R_W2, l] = 1.0
    lane[R_DSUM, l] = 0.0


@njit(inline="always", fastmath=FASTMATH)
def _start_piece(lane, tan):
    """Keep every lane's state at the start of a run (rows R_SX..R_SDS; the tangent rows only
    when ``tan``) and start its extrema, its excess and its previous step's last stage (none)."""
    for l in range(LANES):
        lane[R_MX, l] = abs(lane[R_X, l])
        lane[R_MV, l] = abs(lane[R_V, l])
        lane[R_EX, l] = -np.inf
        lane[R_AP, l] = np.nan  # no previous step in this run: see _excess
        lane[R_SX, l] = lane[R_X, l]
        lane[R_SV, l] = lane[R_V, l]
    if tan:
        for l in range(LANES):
            lane[R_SU1, l] = lane[R_U1, l]
            lane[R_SW1, l] = lane[R_W1, l]
            lane[R_SU2, l] = lane[R_U2, l]
            lane[R_SW2, l] = lane[R_W2, l]
            lane[R_SDS, l] = lane[R_DSUM, l]


@njit(inline="always")
def _control_rows(lane):
    """The rows of a lane set that both accuracy controls read (views, each of shape (LANES,)):
    x, v, the run's max|x| and max|v|, the step h, then the model's coefficients eps*mu,
    eps*beta, eps*k1, eps*k2, gamma, alpha, lambda in the order :func:`rhs.stiffness` takes them."""
    return (lane[R_X], lane[R_V], lane[R_MX], lane[R_MV], lane[R_H],
            lane[R_EM], lane[R_EB], lane[R_EK1], lane[R_EK2], lane[R_G], lane[R_AL], lane[R_LAM])


def _make_flag(width):
    """The step-control flag over ``width`` lanes (a compile-time constant, as the step loops)."""

    @njit(inline="always", fastmath=FASTMATH)
    def flag_pieces(lane, c_end, K, radius):
        """Accuracy control, step 1: flag (row R_FLAG = 1) every lane whose last run of steps failed
        the step test (its largest excess, and the v part of its last step, whose a5 is evaluated
        here at the run's end phase ``c_end``), the stability guard (h * :func:`rhs.stiffness` of the
        run's max|x|, max|v| above :data:`GUARD`), left the escape radius or became non-finite.

        A branch-free pass over all lanes (vectorised); parked and padding lanes pass.
        DESIGN CHOICE: the accuracy control is this function and :func:`_end_piece`, shared by the
        fixed and the adaptive runners, so a change of it is made once."""
        x, v, mx, mv, hv, em, eb, ek1, ek2, g, al, lam = _control_rows(lane)
        F = lane[R_F]
        ap = lane[R_AP]
        ex = lane[R_EX]
        flag = lane[R_FLAG]
        for l in range(width):
            xl = x[l]
            vl = v[l]
            a5 = acc(xl, vl, c_end, em[l], eb[l], ek1[l], ek2[l], g[l], al[l], lam[l], F[l])
            dv = hv[l] * abs(a5 - ap[l]) - K * max(abs(xl), abs(vl))
            sig = hv[l] * stiffness(mx[l], mv[l], em[l], eb[l], ek1[l], ek2[l], g[l], al[l], lam[l])
            # NaN fails every comparison; x - x is NaN for an infinite x too
            ok = ((ex[l] <= 0.0) & (dv <= 0.0) & (sig <= GUARD) & (mx[l] <= radius) & (mv[l] <= radius)
                  & (xl - xl == 0.0) & (vl - vl == 0.0))
            flag[l] = 0.0 if ok else 1.0

    return flag_pieces


_flag_pieces = _make_flag(LANES)
_flag_redo = _make_flag(REDO_WIDTH)


@njit(inline="always", fastmath=FASTMATH)
def _flag_bound(lane, accuracy, radius):
    """Control ``period``, step 1: flag (row R_FLAG = 1) every lane whose last run broke the
    accuracy bound h*rate <= ``accuracy``, left the escape radius or became non-finite.

    A branch-free pass over all LANES lanes (vectorised); parked and padding lanes pass.
    """
    x, v, mx, mv, hv, em, eb, ek1, ek2, g, al, lam = _control_rows(lane)
    flag = lane[R_FLAG]
    for l in range(LANES):
        sig = hv[l] * stiffness(mx[l], mv[l], em[l], eb[l], ek1[l], ek2[l], g[l], al[l], lam[l])
        # NaN fails every comparison; x - x is NaN for an infinite x too
        ok = (sig <= accuracy) & (mx[l] <= radius) & (mv[l] <= radius) & (x[l] - x[l] == 0.0) & (v[l] - v[l] == 0.0)
        flag[l] = 0.0 if ok else 1.0


def _make_redo(lane_tan):
    """:func:`_redo_lockstep` for one tangent count ``lane_tan`` (0, 1, 2; a compile-time constant)."""

    @njit(fastmath=FASTMATH)
    def redo_lockstep(lane, flagged, n_f, ptab, fine_tab, m, j0, j1, K, radius, live, out_refine):
        """Control ``step``: recompute the run of steps ``j0 .. j1 - 1`` of the ``n_f`` flagged lanes
        ``flagged[:n_f]`` at the uniform split ``m`` (2 or 4), REDO_WIDTH lanes at a time in the
        narrow lockstep loops, from each lane's saved start state. A lane whose run passes every
        step test (:func:`_flag_redo`, at h/m) takes the result; the others stay flagged, in order,
        in ``flagged``. Returns how many.

        DESIGN CHOICE: flagged lanes tend to come together (the orbits of a basin cross the same
        fast excursion), and a lane's run recomputed in lockstep costs a fraction of one recomputed
        alone (scalar code, 16 steps with two tangent vectors). A slot's result does not depend on
        the other slots (same vector code per slot; a short group is padded with copies of its last
        lane), so a lane's result is still its own."""
        # DESIGN CHOICE: the narrow buffer is local (LLVM proves its rows apart, as for the wide
        # loops: see run_period), and each tangent count is its own small compiled function: one
        # function holding all three narrow loops took 18 s of a fresh compile (issue 20)
        nb = np.zeros((_N_LANE_ROWS, REDO_WIDTH))
        n = m * (j1 - j0)
        stride = FINE // m
        base = 2 * FINE * j0
        for q in range(2 * n + 1):
            ptab[q] = fine_tab[base + q * stride]
        c_end = ptab[2 * n]
        x = nb[R_X]
        v = nb[R_V]
        mx = nb[R_MX]
        mv = nb[R_MV]
        ap = nb[R_AP]
        ex = nb[R_EX]
        em = nb[R_EM]
        eb = nb[R_EB]
        ek1 = nb[R_EK1]
        ek2 = nb[R_EK2]
        g = nb[R_G]
        al = nb[R_AL]
        lam = nb[R_LAM]
        F = nb[R_F]
        hv = nb[R_H]
        hhv = nb[R_HH]
        h6v = nb[R_H6]
        n_next = 0
        for g0 in range(0, n_f, REDO_WIDTH):
            for sl in range(REDO_WIDTH):
                l = flagged[min(g0 + sl, n_f - 1)]
                for k in range(7):  # the tangent rows are stale without tangents, and then unused
                    nb[R_X + k, sl] = lane[R_SX + k, l]
                for k in range(8):
                    nb[R_EM + k, sl] = lane[R_EM + k, l]
                hs = lane[R_H, l] / m
                hv[sl] = hs
                hhv[sl] = 0.5 * hs
                h6v[sl] = hs / 6.0
                mx[sl] = abs(x[sl])
                mv[sl] = abs(v[sl])
                ex[sl] = -np.inf
                ap[sl] = np.nan  # no previous step in this run: see _excess
            if lane_tan == 0:
                _redo_plain(n, ptab, x, v, mx, mv, ap, ex, K, em, eb, ek1, ek2, g, al, lam, F, hv, hhv, h6v)
            elif lane_tan == 1:
                _redo_t1(n, ptab, x, v, nb[R_U1], nb[R_W1], mx, mv, ap, ex, K, em, eb, ek1, ek2, g, al, lam, F, hv, hhv,
                         h6v)
            else:
                _redo_t2(n, ptab, x, v, nb[R_U1], nb[R_W1], nb[R_U2], nb[R_W2], nb[R_DSUM], mx, mv, ap, ex, K, em, eb, ek1,
                         ek2, g, al, lam, F, hv, hhv, h6v)
            _flag_redo(nb, c_end, K, radius)
            for sl in range(min(REDO_WIDTH, n_f - g0)):
                l = flagged[g0 + sl]
                if nb[R_FLAG, sl] == 0.0:
                    for k in range(7 if lane_tan > 0 else 2):
                        lane[R_X + k, l] = nb[R_X + k, sl]
                    i = live[l]
                    if m > out_refine[i]:
                        out_refine[i] = m
                else:
                    flagged[n_next] = l  # n_next <= g0 + sl: no entry still to be read is overwritten
                    n_next += 1
        return n_next

    return redo_lockstep


_redo_plain_lockstep, _redo_t1_lockstep, _redo_t2_lockstep = _make_redo(0), _make_redo(1), _make_redo(2)


@njit(inline="always", fastmath=FASTMATH)
def _end_piece(lane, live, c_end, N, j0, j1, lane_tan, per_step, accuracy, K, max_refine, radius, fine_tab, fine_ready,
               saved, co, out_refine, out_limited, flagged, ptab):
    """Accuracy control: after the lockstep run of steps ``j0 .. j1 - 1`` of a period, flag the
    lanes whose run failed (by its error estimate when ``per_step``, control ``step``:
    :func:`_flag_pieces`; by the rate bound ``accuracy`` otherwise, control ``period``:
    :func:`_flag_bound`), and have every flagged lane with a trajectory (``live[l]`` >= 0, its
    output row) recomputed by :func:`_recompute_flagged`. ``flagged``, ``ptab``, ``saved``,
    ``co`` are work buffers ((LANES,) int64, (2*REDO_SPLIT*PIECE + 1,), (7,), (8,)).

    DESIGN CHOICE: only the flag pass and the count are inlined into the runners (the pass runs
    after every run of steps and vectorises over the runner's own lane buffer); the recomputation,
    rare on most trajectories, is one compiled function shared by every runner. Inlined, its
    three narrow step loops were copied into each runner at each call site, and numba's IR
    inlining made those copies most of the runners' compile time (issue 20)."""
    if per_step:
        _flag_pieces(lane, c_end, K, radius)
    else:
        _flag_bound(lane, accuracy, radius)
    # DESIGN CHOICE: np.int64(0), not 0: a literal 0 would make numba compile the callee below
    # twice, once for the literal's type (Literal[int](0)) and once for int64 (issue 20)
    n_f = np.int64(0)
    for l in range(LANES):
        if live[l] >= 0 and lane[R_FLAG, l] != 0.0:
            flagged[n_f] = l
            n_f += 1
    if n_f > 0:
        _recompute_flagged(lane, live, flagged, n_f, N, j0, j1, lane_tan, per_step, accuracy, K, max_refine, radius,
                           fine_tab, fine_ready, saved, co, out_refine, out_limited, ptab)


@njit(cache=True, fastmath=FASTMATH)
def _recompute_flagged(lane, live, flagged, n_f, N, j0, j1, lane_tan, per_step, accuracy, K, max_refine, radius,
                       fine_tab, fine_ready, saved, co, out_refine, out_limited, ptab):
    """Recompute the run ``j0 .. j1 - 1`` of the ``n_f`` flagged lanes ``flagged[:n_f]`` from their
    saved start states: under control ``step`` (``per_step``) first in lockstep at the uniform
    splits 2, ..., REDO_SPLIT (:func:`_redo_lockstep`), then alone (:func:`_refine_piece`); under
    control ``period`` alone (:func:`_refine_period`).

    The trajectory's ``out_refine`` rises to the largest split used and ``out_limited`` is set
    where the test could not be met. A lane that escapes is parked for the rest of the period,
    ``live[l]`` becomes -1 and row R_TIN holds the time into the period of the escape (the
    caller records it after the period)."""
    if not fine_ready[0]:  # the refinement table, filled when the group first needs it
        for q in range(2 * FINE * N + 1):
            fine_tab[q] = math.cos(math.pi * q / (FINE * N))
        fine_ready[0] = True
    if per_step:
        m = 2
        while n_f > 0 and m <= REDO_SPLIT and m <= max_refine:
            if lane_tan == 0:
                n_f = _redo_plain_lockstep(lane, flagged, n_f, ptab, fine_tab, m, j0, j1, K, radius, live, out_refine)
            elif lane_tan == 1:
                n_f = _redo_t1_lockstep(lane, flagged, n_f, ptab, fine_tab, m, j0, j1, K, radius, live, out_refine)
            else:
                n_f = _redo_t2_lockstep(lane, flagged, n_f, ptab, fine_tab, m, j0, j1, K, radius, live, out_refine)
            m *= 2
    for f in range(n_f):
        l = flagged[f]
        i = live[l]
        for k in range(8):
            co[k] = lane[R_EM + k, l]
        for k in range(7):
            saved[k] = lane[R_SX + k, l]
        if per_step:
            status, m, t_in, limited = _refine_piece(saved, co, lane[R_H, l], N, j0, j1, lane_tan, K, max_refine,
                                                     radius, fine_tab)
        else:
            status, m, t_in, limited = _refine_period(saved, co, lane[R_H, l], N, j0, j1, lane_tan, accuracy,
                                                      max_refine, radius, fine_tab)
        if m > out_refine[i]:
            out_refine[i] = m
        if limited:
            out_limited[i] = True
        if status == _ESCAPED:
            lane[R_TIN, l] = t_in
            live[l] = -1
            _park(lane, l)
        else:
            for k in range(7 if lane_tan > 0 else 2):  # without tangents only x, v were saved and changed
                lane[R_X + k, l] = saved[k]


@njit
def _piece_end(j, N, dense_stride, per_step):
    """Where the run of steps starting at step ``j`` ends: after :data:`PIECE` steps (control
    ``step``; control ``period``: the whole period), at the period's end, or at the next dense
    output point (``dense_stride`` > 0)."""
    end = min(N, (j // PIECE + 1) * PIECE) if per_step else N
    if dense_stride > 0:
        end = min(end, (j // dense_stride + 1) * dense_stride)
    return end


#: Lockstep width of a set with few active lanes (:mod:`.adaptive` steps only its first NARROW).
NARROW = 8
_narrow_plain, _, _narrow_t2 = _make_steps(NARROW)


@njit(cache=True, fastmath=FASTMATH)
def run_period(lane_set, live, mode, narrow, N, ctab, per_step, accuracy, K, max_refine, radius, fine_tab, fine_ready,
               saved, co, out_refine, out_limited, flagged, ptab, dense_stride, dense_idx, dense_row, out_dense):
    """One forcing period of a lane set (``lane_set``, (_N_LANE_ROWS, LANES)), in runs of steps,
    each followed by the accuracy control (:func:`_end_piece`; ``live[l]`` the output row of
    lane l's trajectory, -1 none). ``mode`` 0: state only, 1: one tangent vector, 2: two and
    the divergence; ``narrow``: step only the first :data:`NARROW` lanes (modes 0 and 2).
    Afterwards row R_TIN holds the time into the period of each lane's escape (NaN: none).

    Dense output (``dense_stride`` > 0): after every ``dense_stride`` steps, x and v of the
    set's lanes ``l < len(dense_idx)`` go to ``out_dense[dense_idx[l], dense_row + k]`` (NaN for
    a lane that escaped), k counting the points of this period.

    DESIGN CHOICE: one compiled function for every runner's periods (the fixed-window runner
    and both sets of the adaptive one), not an inline function: the step loops are then
    compiled once, not copied into each call site of each runner by numba's IR inlining, which
    was most of the runners' compile time (issue 20: a fresh checkout compiled for minutes). The
    set is copied into a local buffer first (2304 numbers, <1 % of a period's work), because a
    local allocation with constant shape is what lets LLVM prove the lane rows apart and
    vectorise the step loops without runtime overlap checks."""
    lane = np.empty((_N_LANE_ROWS, LANES))
    for r in range(_N_LANE_ROWS):
        for l in range(LANES):
            lane[r, l] = lane_set[r, l]
    x = lane[R_X]
    v = lane[R_V]
    u1 = lane[R_U1]
    w1 = lane[R_W1]
    u2 = lane[R_U2]
    w2 = lane[R_W2]
    dsum = lane[R_DSUM]
    mx = lane[R_MX]
    mv = lane[R_MV]
    ap = lane[R_AP]
    ex = lane[R_EX]
    em = lane[R_EM]
    eb = lane[R_EB]
    ek1 = lane[R_EK1]
    ek2 = lane[R_EK2]
    g = lane[R_G]
    al = lane[R_AL]
    lam = lane[R_LAM]
    F = lane[R_F]
    hv = lane[R_H]
    hhv = lane[R_HH]
    h6v = lane[R_H6]
    tin = lane[R_TIN]
    for l in range(LANES):
        tin[l] = np.nan
    count = dense_idx.shape[0]
    j = np.int64(0)  # not a literal 0: see _end_piece
    while j < N:
        end = _piece_end(j, N, dense_stride, per_step)
        _start_piece(lane, mode != 0)
        n = end - j
        sub = ctab[2 * j: 2 * end + 1]
        if mode == 0:
            if narrow:
                _narrow_plain(n, sub, x, v, mx, mv, ap, ex, K, em, eb, ek1, ek2, g, al, lam, F, hv, hhv, h6v)
            else:
                _steps_plain(n, sub, x, v, mx, mv, ap, ex, K, em, eb, ek1, ek2, g, al, lam, F, hv, hhv, h6v)
        elif mode == 1:
            _steps_t1(n, sub, x, v, u1, w1, mx, mv, ap, ex, K, em, eb, ek1, ek2, g, al, lam, F, hv, hhv, h6v)
        elif narrow:
            _narrow_t2(n, sub, x, v, u1, w1, u2, w2, dsum, mx, mv, ap, ex, K, em, eb, ek1, ek2, g, al, lam, F, hv,
                       hhv, h6v)
        else:
            _steps_t2(n, sub, x, v, u1, w1, u2, w2, dsum, mx, mv, ap, ex, K, em, eb, ek1, ek2, g, al, lam, F, hv,
                      hhv, h6v)
        _end_piece(lane, live, ctab[2 * end], N, j, end, mode, per_step, accuracy, K, max_refine, radius, fine_tab,
                   fine_ready, saved, co, out_refine, out_limited, flagged, ptab)
        if dense_stride > 0 and end % dense_stride == 0:
            row = dense_row + end // dense_stride - 1
            for l in range(count):
                out_dense[dense_idx[l], row, 0] = x[l] if live[l] >= 0 else np.nan
                out_dense[dense_idx[l], row, 1] = v[l] if live[l] >= 0 else np.nan
        j = end
    for r in range(_N_LANE_ROWS):
        for l in range(LANES):
            lane_set[r, l] = lane[r, l]


@njit(cache=True, fastmath=FASTMATH)
def _run_block(
    table_idx, co_all, T_all, x0_all, v0_all, N, ntan, n_transient, n_warm, n_periods, n_samples,
    renorm, n_blocks, per_step, accuracy, K, max_refine, radius, dense_stride,
    out_x, out_v, out_l1, out_l2, out_div, out_blk, out_tesc, out_refine, out_limited, out_dense,
    ctab, fine_tab, fine_ready,
):
    """Integrate one block of up to LANES trajectories (indices ``table_idx``) through all phases.

    ``ctab[j] = cos(pi*j/N)``, j = 0..2N, is the group's phase table; ``fine_tab`` (2*FINE*N + 1
    entries, for `_refine_period`) is filled on first use, when ``fine_ready[0]`` is False:
    most blocks never refine, and its cosines cost several percent of a short run.
    """
    count = table_idx.shape[0]
    # DESIGN CHOICE: every per-lane array is a row of one local buffer. LLVM then sees one
    # allocation with rows at constant offsets and proves the step loops free of aliasing; as
    # 21 separate allocations it needed runtime overlap checks, gave up on the 2-tangent loop
    # (left scalar: 5-7x slower) and paid the checks on every step of the others.
    lane = np.empty((_N_LANE_ROWS, LANES))
    x = lane[0]
    v = lane[1]
    u1 = lane[2]
    w1 = lane[3]
    u2 = lane[4]
    w2 = lane[5]
    dsum = lane[6]
    em = lane[9]
    eb = lane[10]
    ek1 = lane[11]
    ek2 = lane[12]
    g = lane[13]
    al = lane[14]
    lam = lane[15]
    F = lane[16]
    hv = lane[17]
    hhv = lane[18]
    h6v = lane[19]
    Tv = lane[20]
    log1 = lane[21]
    log2 = lane[22]
    # rows 7-8 and 23-33: each run's extrema, start state, flag and excess (run_period)
    ap = lane[R_AP]
    tin = lane[R_TIN]
    g1 = lane[34]
    g2 = lane[35]
    ap[:] = 0.0
    dsum[:] = 0.0
    log1[:] = 0.0
    log2[:] = 0.0
    esc = np.zeros(LANES, dtype=np.bool_)
    live = np.full(LANES, -1, dtype=np.int64)  # each lane's output row while it runs (padding: -1)
    live[:count] = table_idx
    saved = np.empty(7)
    co = np.empty(8)
    flagged = np.empty(LANES, dtype=np.int64)
    ptab = np.empty(2 * REDO_SPLIT * PIECE + 1)
    for l in range(LANES):
        i = table_idx[l if l < count else count - 1]
        em[l] = co_all[0, i]
        eb[l] = co_all[1, i]
        ek1[l] = co_all[2, i]
        ek2[l] = co_all[3, i]
        g[l] = co_all[4, i]
        al[l] = co_all[5, i]
        lam[l] = co_all[6, i]
        F[l] = co_all[7, i]
        Tv[l] = T_all[i]
        hv[l] = T_all[i] / N
        hhv[l] = 0.5 * hv[l]
        h6v[l] = hv[l] / 6.0
        x[l] = x0_all[i]
        v[l] = v0_all[i]
        u1[l] = 1.0
        w1[l] = 0.0
        u2[l] = 0.0
        w2[l] = 1.0

    n_total = n_transient + n_periods
    p_tan = n_transient - n_warm if n_transient > n_warm else 0
    first_sample = n_periods - n_samples
    dense_on = out_dense.shape[0] > 0
    dpp = N // dense_stride if dense_on else 0  # dense points per period
    wide = np.bool_(False)  # run_period's `narrow`; not the literal False: see _end_piece

    for p in range(n_total):
        tan_on = ntan > 0 and p >= p_tan
        in_window = p >= n_transient
        if p == n_transient:
            for l in range(LANES):
                dsum[l] = 0.0
        lane_tan = ntan if tan_on else 0
        ds = dense_stride if (dense_on and in_window) else 0
        # the period in runs of steps (PIECE, or up to the next dense point); after each run the
        # accuracy control recomputes the run of the lanes it flags
        run_period(lane, live, lane_tan, wide, N, ctab, per_step, accuracy, K, max_refine, radius, fine_tab,
                   fine_ready, saved, co, out_refine, out_limited, flagged, ptab, ds, table_idx,
                   (p - n_transient) * dpp, out_dense)
        for l in range(count):
            if tin[l] == tin[l]:  # escaped in this period (parked by the control)
                esc[l] = True
                out_tesc[table_idx[l]] = p * Tv[l] + tin[l]

        # tangent renormalisation (Gram-Schmidt) at the end of the warm-up and every `renorm` periods
        if tan_on:
            q_end = p + 1 - n_transient  # periods of the window completed
            if q_end <= 0:  # warm-up: renormalise too, or the two vectors collapse onto one direction
                do_norm = (p + 1 - p_tan) % renorm == 0 or q_end == 0
            else:
                do_norm = q_end % renorm == 0 or p + 1 == n_total
            if do_norm:
                b = 0
                if q_end > 0:
                    b = ((q_end - 1) * n_blocks) // n_periods
                # branch-free over all lanes (vectorised); a parked lane holds (1, 0), (0, 1):
                # its norms are exactly 1 and add log(1) = 0
                for l in range(LANES):
                    n1 = math.sqrt(u1[l] * u1[l] + w1[l] * w1[l])
                    u1[l] /= n1
                    w1[l] /= n1
                    g1[l] = n1
                    if ntan > 1:
                        for _ in range(2):  # Gram-Schmidt twice: exact orthogonality ("twice is enough")
                            dot = u2[l] * u1[l] + w2[l] * w1[l]
                            u2[l] -= dot * u1[l]
                            w2[l] -= dot * w1[l]
                        n2 = math.sqrt(u2[l] * u2[l] + w2[l] * w2[l])
                        u2[l] /= n2
                        w2[l] /= n2
                        g2[l] = n2
                if q_end > 0:
                    for l in range(count):
                        lg = math.log(g1[l])
                        log1[l] += lg
                        out_blk[table_idx[l], b] += lg
                        if ntan > 1:
                            log2[l] += math.log(g2[l])

        if in_window:
            q = p - n_transient
            if q >= first_sample:
                for l in range(count):
                    i = table_idx[l]
                    if esc[l]:
                        out_x[i, q - first_sample] = np.nan
                        out_v[i, q - first_sample] = np.nan
                    else:
                        out_x[i, q - first_sample] = x[l]
                        out_v[i, q - first_sample] = v[l]

    for l in range(count):
        i = table_idx[l]
        if esc[l] or ntan == 0:
            out_l1[i] = np.nan
            out_l2[i] = np.nan
            out_div[i] = np.nan
            continue
        window = n_periods * Tv[l]
        out_l1[i] = log1[l] / window
        if ntan > 1:
            out_l2[i] = log2[l] / window
            out_div[i] = dsum[l] / window
        else:
            out_l2[i] = np.nan
            out_div[i] = np.nan


@njit(cache=True, nogil=True)
def _run_group(
    idx, co_all, T_all, x0_all, v0_all, N, ntan, n_transient, n_warm, n_periods, n_samples,
    renorm, n_blocks, per_step, accuracy, K, max_refine, radius, dense_stride,
    out_x, out_v, out_l1, out_l2, out_div, out_blk, out_tesc, out_refine, out_limited, out_dense,
):
    # forcing phase tables, shared by the group's blocks (one N)
    ctab = np.empty(2 * N + 1)
    for j in range(2 * N + 1):
        ctab[j] = math.cos(math.pi * j / N)
    fine_tab = np.empty(2 * FINE * N + 1)
    fine_ready = np.zeros(1, dtype=np.bool_)
    for start in range(0, idx.shape[0], LANES):
        stop = min(start + LANES, idx.shape[0])
        _run_block(
            idx[start:stop], co_all, T_all, x0_all, v0_all, N, ntan, n_transient, n_warm, n_periods,
            n_samples, renorm, n_blocks, per_step, accuracy, K, max_refine, radius, dense_stride,
            out_x, out_v, out_l1, out_l2, out_div, out_blk, out_tesc, out_refine, out_limited, out_dense,
            ctab, fine_tab, fine_ready,
        )


def integrate_groups(
    coefficients: np.ndarray,
    T: np.ndarray,
    x0: np.ndarray,
    v0: np.ndarray,
    steps: np.ndarray,
    *,
    tangents: int,
    transient_periods: int,
    warmup_periods: int,
    periods: int,
    samples: int,
    renorm_periods: int,
    lle_blocks: int,
    accuracy: float,
    max_refinement: int,
    escape_radius: float,
    step_control: str = "step",
    dense_points_per_period: int = 0,
) -> dict[str, np.ndarray]:
    """Integrate ``n`` trajectories; trajectories sharing a step count N run in lockstep blocks.

    ``coefficients`` (8, n) from :func:`rhs.coefficient_rows`; ``T`` (n,) forcing periods;
    ``x0``, ``v0`` (n,) initial state; ``steps`` (n,) RK4 steps per period (int). Returns raw
    per-trajectory arrays: ``x``, ``v`` (n, samples); ``lle``, ``lle2``, ``div_mean`` (n,)
    in 1/time; ``blocks`` (n, lle_blocks) summed log growth per block; ``escape_time`` (n,)
    (NaN when bounded); ``refinement`` (n,) largest step refinement used (1: none);
    ``limited`` (n,) accuracy bound not met even at ``max_refinement``; and, when
    ``dense_points_per_period`` > 0, ``dense`` (n, periods*dense_points_per_period, 2).
    """
    n = T.shape[0]
    out = {
        "x": np.full((n, samples), np.nan),
        "v": np.full((n, samples), np.nan),
        "lle": np.full(n, np.nan),
        "lle2": np.full(n, np.nan),
        "div_mean": np.full(n, np.nan),
        "blocks": np.zeros((n, lle_blocks)),
        "escape_time": np.full(n, np.nan),
        "refinement": np.ones(n, dtype=np.int32),
        "limited": np.zeros(n, dtype=np.bool_),
    }
    dpp = int(dense_points_per_period)
    dense = np.full((n if dpp else 0, periods * dpp, 2), np.nan)
    co = np.ascontiguousarray(coefficients, dtype=np.float64)
    for N in np.unique(steps):
        idx = np.flatnonzero(steps == N).astype(np.int64)
        stride = int(N) // dpp if dpp else 0
        _run_group(
            idx, co, T, x0, v0, int(N), int(tangents), int(transient_periods), int(warmup_periods),
            int(periods), int(samples), int(renorm_periods), int(lle_blocks), step_control == "step",
            float(accuracy), accuracy_constant(accuracy), int(max_refinement), float(escape_radius), stride,
            out["x"], out["v"], out["lle"], out["lle2"], out["div_mean"], out["blocks"],
            out["escape_time"], out["refinement"], out["limited"], dense,
        )
    if dpp:
        out["dense"] = dense
    return out
