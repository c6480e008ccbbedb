"""Accuracy control of the lockstep runs (option ``step_control``): which runs of steps failed,
and their recomputation at a finer step.

Two kinds, one loop (:func:`.period_runner.run_period`, shared by both runners, through
:func:`end_piece`):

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
  (benchmarks/kernels.py). A run whose rate bound (h times :func:`rhs.stiffness` of the run's
  max|x|, max|v|) is at most that h*rate already passes, estimate or not (:func:`_flag_pieces`),
  and a set takes a run in the step loops without the estimate where, the period before, that
  run had at most REDO_WIDTH lanes the bound did not pass (:func:`needs_estimate`,
  :func:`run_end`; issue 20): an easy trajectory pays for the estimate only in the runs that
  need it, and a lane the bound fails there is recomputed with it (:func:`_recompute_pieces`).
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
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._numba_setup import FASTMATH
from .lanes import (
    LANES, R_AP, R_EM, R_EX, R_F, R_FLAG, R_H, R_H6, R_HH, R_MV, R_MX, R_SDS, R_SU1, R_SU2, R_SV,
    R_SW1, R_SW2, R_SX, R_TIN, R_U1, R_U2, R_V, R_W1, R_W2, R_X, R_DSUM, R_EB, R_EK1, R_EK2, R_G, R_AL, R_LAM, R_EST,
    R_RUNS, N_STEP_ROWS, fill_step_rows, fill_step_rows_of, park,
)
from .rhs import acc, dadv, dadx, stiffness
from .step_loops import make_steps

__all__ = ["FINE", "PIECE", "GUARD", "REDO_WIDTH", "REDO_SPLIT", "SKIP_RATIO", "STEP_TEST_FACTOR", "accuracy_constant",
           "bound_rate", "start_piece", "needs_estimate", "run_end", "note_run", "end_piece", "recompute_run"]

#: Finest step split whose forcing phases come from a table (see `_refine_period`).
FINE = 8

# Status codes of the per-lane refinement.
_OK = 0
_ESCAPED = 1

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

#: Lockstep width of the recomputation of flagged runs (:func:`_redo_lockstep`).
#: DESIGN CHOICE: 8, one AVX-512 vector. 16 gave the same bits and no time on the Fig. 15 basin's
#: points (issue 20, 100 x 100 at defaults, alternating on a Zen 5: 5.67-5.70 s against 5.42-5.79 s).
REDO_WIDTH = 8
#: Largest uniform split at which flagged runs are recomputed in lockstep before a lane's run is
#: recomputed alone (:func:`_refine_piece`).
#: DESIGN CHOICE: 4. At 8 the same points took 5.93-5.95 s against 5.93-6.11 s, and settling moved
#: (2 771 832 periods against 2 784 634): split 8 in lockstep runs every step of the run at h/8,
#: where the lone refinement splits only the steps that need it.
REDO_SPLIT = 4
_redo_plain, _redo_t1, _redo_t2 = make_steps(REDO_WIDTH)


@njit(inline="always", fastmath=FASTMATH)
def _state_stages(x, v, a1, c1, c2, em, eb, ek1, ek2, g, al, lam, F, hh, hs):
    """RK4's stages 2-4 of a lane's state (x, v) for a sub-step ``hs`` (``hh`` its half) from the
    first stage's acceleration ``a1``, at forcing phases c1 (mid-step) and c2 (its end): the
    states (x2, v2), (x3, v3), (x4, v4) and their accelerations a2, a3, a4."""
    x2 = x + hh * v
    v2 = v + hh * a1
    a2 = acc(x2, v2, c1, em, eb, ek1, ek2, g, al, lam, F)
    x3 = x + hh * v2
    v3 = v + hh * a2
    a3 = acc(x3, v3, c1, em, eb, ek1, ek2, g, al, lam, F)
    x4 = x + hs * v3
    v4 = v + hs * a3
    a4 = acc(x4, v4, c2, em, eb, ek1, ek2, g, al, lam, F)
    return x2, v2, a2, x3, v3, a3, x4, v4, a4


@njit(inline="always", fastmath=FASTMATH)
def _tangent_vector_step(p, q, jx1, d1, jx2, d2, jx3, d3, jx4, d4, hh, hs, h6):
    """One RK4 sub-step of a tangent vector (p, q) of the linearised flow p' = q,
    q' = jx p + d q, with the Jacobian's entries (jx, d) at the state's four stages."""
    k1u = q
    k1w = jx1 * p + d1 * q
    k2u = q + hh * k1w
    k2w = jx2 * (p + hh * k1u) + d2 * k2u
    k3u = q + hh * k2w
    k3w = jx3 * (p + hh * k2u) + d3 * k3u
    k4u = q + hs * k3w
    k4w = jx4 * (p + hs * k3u) + d4 * k4u
    return p + h6 * (k1u + 2.0 * k2u + 2.0 * k3u + k4u), q + h6 * (k1w + 2.0 * k2w + 2.0 * k3w + k4w)


@njit(inline="always", fastmath=FASTMATH)
def _tangent_step(x, v, x2, v2, x3, v3, x4, v4, c0, c1, c2, em, eb, ek1, ek2, g, al, lam, p, q, r, sv, ds, hh, hs, h6,
                  ntan):
    """One RK4 sub-step of a lane's tangent vectors (p, q) and, with ``ntan`` > 1, (r, sv) and the
    divergence integral ``ds``, along the state's stages (x, v), (x2, v2), (x3, v3), (x4, v4) at
    forcing phases c0, c1, c1, c2; ``hh``, ``hs``, ``h6`` the half, whole and sixth sub-step.
    Returns the new (p, q, r, sv, ds). Shared by both controls' single-lane recomputation."""
    jx1 = dadx(x, v, c0, em, eb, ek1, ek2, g, al, lam)
    d1 = dadv(x, v, em, eb, ek1, ek2)
    jx2 = dadx(x2, v2, c1, em, eb, ek1, ek2, g, al, lam)
    d2 = dadv(x2, v2, em, eb, ek1, ek2)
    jx3 = dadx(x3, v3, c1, em, eb, ek1, ek2, g, al, lam)
    d3 = dadv(x3, v3, em, eb, ek1, ek2)
    jx4 = dadx(x4, v4, c2, em, eb, ek1, ek2, g, al, lam)
    d4 = dadv(x4, v4, em, eb, ek1, ek2)
    p, q = _tangent_vector_step(p, q, jx1, d1, jx2, d2, jx3, d3, jx4, d4, hh, hs, h6)
    if ntan > 1:
        r, sv = _tangent_vector_step(r, sv, jx1, d1, jx2, d2, jx3, d3, jx4, d4, hh, hs, h6)
        ds += h6 * (d1 + 2.0 * d2 + 2.0 * d3 + d4)
    return p, q, r, sv, ds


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
            x2, v2, a2, x3, v3, a3, x4, v4, a4 = _state_stages(x, v, a1, c1, c2, em, eb, ek1, ek2, g, al, lam, F, hh,
                                                               hs)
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
                p, q, r, sv, ds = _tangent_step(x, v, x2, v2, x3, v3, x4, v4, c0, c1, c2, em, eb, ek1, ek2, g, al, lam,
                                                p, q, r, sv, ds, hh, hs, h6, ntan)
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
            x2, v2, a2, x3, v3, a3, x4, v4, a4 = _state_stages(x, v, a1, c1, c2, em, eb, ek1, ek2, g, al, lam, F, hh,
                                                               hs)
            if ntan > 0:
                p, q, r, sv, ds = _tangent_step(x, v, x2, v2, x3, v3, x4, v4, c0, c1, c2, em, eb, ek1, ek2, g, al, lam,
                                                p, q, r, sv, ds, hh, hs, h6, ntan)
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


_RATE_PER_ACCURACY = STEP_TEST_FACTOR ** -0.25


@njit(inline="always")
def bound_rate(accuracy):
    """The h*rate the step test allows, accuracy / STEP_TEST_FACTOR^(1/4) (:func:`accuracy_constant`):
    a run whose rate bound is at most this passes without its error estimate (:func:`_flag_pieces`)."""
    return accuracy * _RATE_PER_ACCURACY


@njit(inline="always")
def needs_estimate(lane, j):
    """Whether the set's run of steps from step ``j`` of the period computes the error estimate:
    where the set's run there last period had more than :data:`REDO_WIDTH` lanes that their rate
    bound alone did not pass (row R_RUNS, :func:`note_run`), and past the runs it records.

    DESIGN CHOICE: one decision for the set, since its lanes step in lockstep, and one per phase
    of the period, from the period before: the lanes of a set are driven by the same forcing, so
    a basin's fast excursions come at the same runs of every period (Fig. 15: a set's easy and
    hard runs alternate within each period; deciding from the run just before made the step
    control 1.36x dearer there). The few lanes of a set that need the estimate are cheaper
    recomputed with it (:func:`_recompute_pieces`: one narrow group of REDO_WIDTH lanes, an
    eighth of the set's work) than every lane's steps made dearer by it (about a sixth); many
    are not. Either way each lane's result is the same (:func:`_flag_pieces`): the decision costs
    time, not bits."""
    r = j // PIECE
    return r >= LANES or lane[R_RUNS, r] != 0.0


@njit(inline="always")
def run_end(lane, j, N, dense_stride, per_step, long_run):
    """Where the run of steps starting at step ``j`` of the period ends: after :data:`PIECE` steps
    (control ``step``), after the following runs that needed no estimate last period either (a
    ``long_run``: a set's run without the estimate, or a narrowed set's run that needed none
    last period, :func:`needs_estimate`), after the whole period (control ``period``), and at the
    latest at the next dense output point (``dense_stride`` > 0).

    DESIGN CHOICE: a run without the estimate is as long as the period before allows, since the
    flag pass and the saved start state after each run of 16 steps cost an easy trajectory a
    tenth of its steps/s (issue 20). A lane that the long run's bound does not pass is
    recomputed in runs of PIECE steps (:func:`end_piece`), so its result is the same as if the
    set had taken those from the start."""
    if not per_step:
        end = N
    else:
        end = min(N, (j // PIECE + 1) * PIECE)
        if long_run:
            while end < N and not needs_estimate(lane, end):
                end = min(N, end + PIECE)
    if dense_stride > 0:
        end = min(end, (j // dense_stride + 1) * dense_stride)
    return end


@njit(inline="always")
def note_run(lane, live, j0, j1, width):
    """After the run ``j0 .. j1 - 1`` (control ``step``): record in row R_RUNS, for each run of
    PIECE steps it covers, whether more than REDO_WIDTH lanes with a trajectory (``live[l]`` >= 0,
    in the first ``width`` lanes) needed the estimate (row R_EST, from :func:`_flag_pieces`'s
    pass); in a narrowed set (``width`` < LANES), whether any lane's run failed (row R_FLAG):
    :func:`needs_estimate`.

    DESIGN CHOICE: a narrowed set computes the estimate in every run (:mod:`.period_runner`), so
    the record decides only its runs' length: where a lane failed last period the run stays
    PIECE steps long, so that a failure is recomputed from that run's start, not from a long
    run's (:func:`_recompute_pieces` takes every run of it again)."""
    wide = width == LANES
    row = R_EST if wide else R_FLAG
    n = 0
    for l in range(width):
        if live[l] >= 0 and lane[row, l] != 0.0:
            n += 1
    hard = 1.0 if n > (REDO_WIDTH if wide else 0) else 0.0
    for r in range(j0 // PIECE, min(LANES, (j1 - 1) // PIECE + 1)):
        lane[R_RUNS, r] = hard


@njit(inline="always", fastmath=FASTMATH)
def start_piece(lane, tan, width):
    """Keep the state of each of the first ``width`` lanes at the start of a run (rows
    R_SX..R_SDS; the tangent rows only when ``tan``) and start its extrema, its excess and its
    previous step's last stage (none)."""
    for l in range(width):
        lane[R_MX, l] = abs(lane[R_X, l])
        lane[R_MV, l] = abs(lane[R_V, l])
        lane[R_EX, l] = -np.inf
        lane[R_AP, l] = np.nan  # no previous step in this run: see _excess
        lane[R_SX, l] = lane[R_X, l]
        lane[R_SV, l] = lane[R_V, l]
    if tan:
        for l in range(width):
            lane[R_SU1, l] = lane[R_U1, l]
            lane[R_SW1, l] = lane[R_W1, l]
            lane[R_SU2, l] = lane[R_U2, l]
            lane[R_SW2, l] = lane[R_W2, l]
            lane[R_SDS, l] = lane[R_DSUM, l]


@njit(inline="always", fastmath=FASTMATH)
def _flag_pieces(lane, c_end, K, rate, radius, width):
    """Accuracy control, step 1: flag (row R_FLAG = 1) each of the first ``width`` lanes (of
    the set, or of the recomputation's narrow buffer) whose last run of steps failed the test,
    the stability guard (h * :func:`rhs.stiffness` of the run's max|x|, max|v| above
    :data:`GUARD`), left the escape radius or became non-finite.

    The test passes where the run's rate bound h * :func:`rhs.stiffness` (max|x|, max|v|) is
    at most ``rate`` (:func:`bound_rate`: the h*rate the step test allows), or else where every
    step passed the step test (its largest excess, and the v part of its last step, whose a5
    is evaluated here at the run's end phase ``c_end``). Row R_EST says which lanes needed the
    second (1) and which the first sufficed for (0): :func:`needs_estimate`. Row R_EX is left
    holding the run's largest excess over the test, its last step's v part included
    (:func:`_next_split`).

    DESIGN CHOICE: the bound first. The step test compares the step's h*rate, as its estimate
    measures it, with ``rate``, and the bound is an upper bound of h*rate over the whole run:
    where even the bound passes, so does the estimate, to leading order (Fig. 7's and Fig.
    15's workloads, issue 20: of 31360 runs with the bound at most 1.2 ``rate``, none failed
    the estimate). So a run that the bound passes needs no estimate, and an easy trajectory's
    runs take the step loops without it (:func:`.step_loops.make_steps`); a run without its
    estimate (``ap`` NaN from :func:`start_piece`, so the second test fails) passes by the
    bound or is recomputed with it.

    A branch-free pass (vectorised); parked and padding lanes pass.
    DESIGN CHOICE: the accuracy control is this function and :func:`end_piece`, shared by the
    fixed and the adaptive runners, so a change of it is made once."""
    # DESIGN CHOICE: the rows indexed in place, not taken as views: each view of a row is a
    # reference-counted array, and this pass runs after every run of steps (issue 20: numba's
    # NRT_incref and NRT_decref were 5 % of the plain benchmark's kernel time, 10 % of Fig. 15's)
    for l in range(width):
        xl, vl = lane[R_X, l], lane[R_V, l]
        mx, mv = lane[R_MX, l], lane[R_MV, l]
        em, eb, ek1, ek2 = lane[R_EM, l], lane[R_EB, l], lane[R_EK1, l], lane[R_EK2, l]
        g, al, lam = lane[R_G, l], lane[R_AL, l], lane[R_LAM, l]
        h = lane[R_H, l]
        a5 = acc(xl, vl, c_end, em, eb, ek1, ek2, g, al, lam, lane[R_F, l])
        dv = h * abs(a5 - lane[R_AP, l]) - K * max(abs(xl), abs(vl))
        sig = h * stiffness(mx, mv, em, eb, ek1, ek2, g, al, lam)
        by_bound = sig <= rate
        e = lane[R_EX, l]
        # NaN fails every comparison; x - x is NaN for an infinite x too
        ok = ((by_bound | ((e <= 0.0) & (dv <= 0.0))) & (sig <= GUARD) & (mx <= radius)
              & (mv <= radius) & (xl - xl == 0.0) & (vl - vl == 0.0))
        lane[R_FLAG, l] = 0.0 if ok else 1.0
        lane[R_EST, l] = 0.0 if by_bound else 1.0
        lane[R_EX, l] = dv if dv > e else e  # the run's largest excess, its last step's v part too: _next_split


@njit(inline="always", fastmath=FASTMATH)
def _flag_bound(lane, accuracy, radius, width):
    """Control ``period``, step 1: flag (row R_FLAG = 1) each of the first ``width`` lanes whose
    last run broke the accuracy bound h*rate <= ``accuracy``, left the escape radius or became
    non-finite.

    A branch-free pass (vectorised); parked and padding lanes pass.
    """
    for l in range(width):  # rows indexed in place, as in _flag_pieces
        xl, vl = lane[R_X, l], lane[R_V, l]
        mx, mv = lane[R_MX, l], lane[R_MV, l]
        sig = lane[R_H, l] * stiffness(mx, mv, lane[R_EM, l], lane[R_EB, l], lane[R_EK1, l], lane[R_EK2, l],
                                       lane[R_G, l], lane[R_AL, l], lane[R_LAM, l])
        # NaN fails every comparison; x - x is NaN for an infinite x too
        ok = (sig <= accuracy) & (mx <= radius) & (mv <= radius) & (xl - xl == 0.0) & (vl - vl == 0.0)
        lane[R_FLAG, l] = 0.0 if ok else 1.0


#: A failed run skips a uniform split that its own error estimate says it would fail too
#: (:func:`_next_split`): where its largest excess ratio, estimate over test, is above
#: SKIP_RATIO times the 16-fold drop a halved step gives the estimate.
#: DESIGN CHOICE: measured on the Fig. 15 workload (62 bounded points, 300 periods, 42971
#: flagged runs, a scalar emulation of the control's decisions; issue 20): every run that
#: passed at split 2 had its ratio bound below 1.1 x 16 (17.6), and 18080 runs failed at
#: split 2 and passed at 4, of which 1.25 x 16 = 20 sends 13938 (77 %) to split 4 at once and
#: none that split 2 would have passed. A skipped split costs a run's steps twice over at half
#: the step; a split tried in vain, its steps once over.
SKIP_RATIO = 1.25


@njit(inline="always", fastmath=FASTMATH)
def _next_split(buf, l, m, K):
    """The uniform split to recompute lane ``l``'s failed run at, after its run at split ``m`` (1,
    2, 4): 2m, or 4m, 8m ... where the splits between would fail too by the run's own numbers,
    read from ``buf`` (the set's lane buffer at m = 1, the recomputation's narrow one after):
    its largest excess over the test (row R_EX, :func:`_flag_pieces`), its extrema and its
    step h/m (row R_H).

    The excess is est - K*s at the worst step, with its scale s = max(|x|, |v|) at most the
    run's max(max|x|, max|v|), so 1 + excess / (K * that) is a lower bound of that step's ratio
    est / (K*s); the estimate drops 16-fold per halved step (fourth order), so a split whose
    predicted ratio is above :data:`SKIP_RATIO` is skipped. So is one whose step the run's rate
    bound puts above the guard (h/m * :func:`rhs.stiffness` of its extrema above :data:`GUARD`).
    NaN (a run without its estimate, a non-finite state) skips nothing. A result beyond
    REDO_SPLIT sends the run to :func:`_refine_piece`."""
    mx = buf[R_MX, l]
    mv = buf[R_MV, l]
    lb = 1.0 + buf[R_EX, l] / (K * max(mx, mv))
    sig = buf[R_H, l] * stiffness(mx, mv, buf[R_EM, l], buf[R_EB, l], buf[R_EK1, l], buf[R_EK2, l], buf[R_G, l],
                                  buf[R_AL, l], buf[R_LAM, l])
    f = 2.0
    while f * m < 2 * REDO_SPLIT and (lb > SKIP_RATIO * f ** 4 or sig > GUARD * f):
        f *= 2.0
    return f * m


def _make_redo(lane_tan):
    """:func:`_redo_lockstep` for one tangent count ``lane_tan`` (0, 1, 2; a compile-time constant)."""

    @njit(fastmath=FASTMATH)
    def redo_lockstep(lane, flagged, n_f, ptab, fine_tab, m, j0, j1, K, rate, radius, live, out_refine):
        """Control ``step``: recompute the run of steps ``j0 .. j1 - 1`` of the ``n_f`` flagged lanes
        ``flagged[:n_f]`` at the uniform split ``m`` (1, 2 or 4), REDO_WIDTH lanes at a time in the
        narrow lockstep loops, from each lane's saved start state; a lane whose next split (row
        R_FLAG of ``lane``) is above m waits, untouched. A lane whose run passes every step test
        (:func:`_flag_pieces`, at h/m) takes the result; the others stay flagged in ``flagged``,
        the waiting ones first, each failed one with its next split (:func:`_next_split`).
        Returns how many. At m = 1 the run is the set's own run again, with the
        error estimate (a run taken without it that its rate bound did not pass).

        DESIGN CHOICE: flagged lanes tend to come together (the orbits of a basin cross the same
        fast excursion), and a lane's run recomputed in lockstep costs a fraction of one recomputed
        alone (scalar code, 16 steps with two tangent vectors). A slot's result does not depend on
        the other slots (same vector code per slot; a short group is padded with copies of its last
        lane), so a lane's result is still its own."""
        # DESIGN CHOICE: the narrow buffer is local (LLVM proves its rows apart, as for the wide
        # loops: see run_period), and each tangent count is its own small compiled function: one
        # function holding all three narrow loops took 18 s of a fresh compile (issue 20)
        nb = np.zeros((N_STEP_ROWS, REDO_WIDTH))
        n = m * (j1 - j0)
        stride = FINE // m
        base = 2 * FINE * j0
        for q in range(2 * n + 1):
            ptab[q] = fine_tab[base + q * stride]
        c_end = ptab[2 * n]
        # lanes whose next split (row R_FLAG, :func:`_next_split`) is above m wait, first in the list
        now = np.empty(n_f, dtype=np.int64)
        n_now = 0
        n_next = 0
        for f in range(n_f):
            l = flagged[f]
            if lane[R_FLAG, l] > m:
                flagged[n_next] = l  # n_next <= f: no entry still to be read is overwritten
                n_next += 1
            else:
                now[n_now] = l
                n_now += 1
        for g0 in range(0, n_now, REDO_WIDTH):
            for sl in range(REDO_WIDTH):
                l = now[min(g0 + sl, n_now - 1)]
                for k in range(7):  # the tangent rows are stale without tangents, and then unused
                    nb[R_X + k, sl] = lane[R_SX + k, l]
                for k in range(8):
                    nb[R_EM + k, sl] = lane[R_EM + k, l]
                hs = lane[R_H, l] / m
                nb[R_H, sl] = hs
                nb[R_HH, sl] = 0.5 * hs
                nb[R_H6, sl] = hs / 6.0
                nb[R_MX, sl] = abs(nb[R_X, sl])
                nb[R_MV, sl] = abs(nb[R_V, sl])
                nb[R_EX, sl] = -np.inf
                nb[R_AP, sl] = np.nan  # no previous step in this run: see _excess
            fill_step_rows_of(nb, REDO_WIDTH)
            if lane_tan == 0:
                _redo_plain(n, ptab, 0, nb, K)
            elif lane_tan == 1:
                _redo_t1(n, ptab, 0, nb, K)
            else:
                _redo_t2(n, ptab, 0, nb, K)
            _flag_pieces(nb, c_end, K, rate, radius, REDO_WIDTH)
            for sl in range(min(REDO_WIDTH, n_now - g0)):
                l = now[g0 + sl]
                if nb[R_FLAG, sl] == 0.0:
                    for k in range(7 if lane_tan > 0 else 2):
                        lane[R_X + k, l] = nb[R_X + k, sl]
                    i = live[l]
                    if m > out_refine[i]:
                        out_refine[i] = m
                else:
                    lane[R_FLAG, l] = _next_split(nb, sl, m, K)
                    flagged[n_next] = l
                    n_next += 1
        return n_next

    return redo_lockstep


_redo_plain_lockstep, _redo_t1_lockstep, _redo_t2_lockstep = _make_redo(0), _make_redo(1), _make_redo(2)


@njit(inline="always", fastmath=FASTMATH)
def end_piece(lane, live, c_end, per_step, accuracy, K, rate, radius, width):
    """Accuracy control, after the lockstep run of steps of a period: flag the lanes whose run
    failed (control ``step``, ``per_step``: by its rate bound against ``rate`` or its error
    estimate, :func:`_flag_pieces`; control ``period``: by the rate bound ``accuracy``,
    :func:`_flag_bound`); returns how many flagged lanes have a trajectory (``live[l]`` >= 0, its
    output row), which :func:`recompute_run` then recomputes. Only the first ``width`` lanes are
    looked at (the lanes the set stepped; the others have no trajectory).

    DESIGN CHOICE: only the flag pass and the count are inlined into the runners (the pass runs
    after every run of steps and vectorises over the runner's own lane buffer); the recomputation,
    rare on most trajectories, is one compiled function shared by every runner. Inlined, its
    three narrow step loops were copied into each runner at each call site, and numba's IR
    inlining made those copies most of the runners' compile time (issue 20).

    DESIGN CHOICE: the work buffers are :func:`recompute_run`'s arguments, not this function's:
    numba's IR inlining gives each array argument of an inlined call a reference count taken and
    dropped, twice an atomic operation per run of steps (issue 20: with them here, NRT_incref and
    NRT_decref were 3 % of the plain benchmark's kernel time, perf). The count is branch-free, so
    it vectorises; the flagged lanes are listed only where there are any."""
    if not per_step:
        _flag_bound(lane, accuracy, radius, width)
    else:
        _flag_pieces(lane, c_end, K, rate, radius, width)
    hit = 0
    for l in range(width):
        hit += (live[l] >= 0) & (lane[R_FLAG, l] != 0.0)
    return hit


@njit(cache=True, fastmath=FASTMATH)
def recompute_run(lane, live, N, j0, j1, lane_tan, per_step, estimated, long_run, accuracy, K, rate, max_refine,
                  radius, fine_tab, fine_ready, saved, co, out_refine, out_limited, flagged, ptab, width):
    """Recompute the run ``j0 .. j1 - 1`` of every lane :func:`end_piece` flagged that has a
    trajectory: by :func:`_recompute_pieces` after a ``long_run`` (:func:`run_end`), else by
    :func:`_recompute_flagged`.

    A long run's result is that of its runs of :data:`PIECE` steps taken one by one, bit for bit:
    a lane it does not flag passed the guard, the escape radius and, over the whole run, the rate
    bound (so each of its runs passes them, their extrema being at most the whole run's) or
    every step's test; a lane it flags is recomputed in those runs from its saved start.
    ``flagged``, ``ptab``, ``saved``, ``co`` are work buffers ((LANES,) int64,
    (2*REDO_SPLIT*PIECE + 1,), (7,), (8,))."""
    # DESIGN CHOICE: np.int64(0), not 0: a literal 0 would make numba compile the callee below
    # twice, once for the literal's type (Literal[int](0)) and once for int64 (issue 20)
    n_f = np.int64(0)
    for l in range(width):
        if live[l] >= 0 and lane[R_FLAG, l] != 0.0:
            flagged[n_f] = l
            n_f += 1
    if n_f == 0:
        return
    if per_step and long_run:
        _recompute_pieces(lane, live, flagged, n_f, N, j0, j1, lane_tan, K, rate, max_refine, radius, fine_tab,
                          fine_ready, saved, co, out_refine, out_limited, ptab)
    else:
        _recompute_flagged(lane, live, flagged, n_f, N, j0, j1, lane_tan, per_step, estimated, accuracy, K, rate,
                           max_refine, radius, fine_tab, fine_ready, saved, co, out_refine, out_limited, ptab)


@njit(cache=True, fastmath=FASTMATH)
def _recompute_pieces(lane, live, flagged, n_f, N, j0, j1, lane_tan, K, rate, max_refine, radius, fine_tab,
                      fine_ready, saved, co, out_refine, out_limited, ptab):
    """Control ``step``, a long run ``j0 .. j1 - 1`` (:func:`run_end`: without the error estimate,
    or a narrowed set's; any length up to the period): recompute its ``n_f`` flagged lanes ``flagged[:n_f]`` from their saved start
    states in runs of :data:`PIECE` steps (the runs of a set with the estimate), each as
    :func:`_recompute_flagged` does from split 1 (with the estimate), each starting where the one
    before ended. A lane that escapes is left out of the runs after."""
    todo = np.empty(LANES, dtype=np.int64)
    j = j0
    while j < j1:
        end = min(j1, (j // PIECE + 1) * PIECE)
        n = np.int64(0)  # not a literal 0: see recompute_run
        for f in range(n_f):
            l = flagged[f]
            if live[l] >= 0:
                todo[n] = l
                n += 1
        if n == 0:
            return
        # np.bool_, not the literals True and False, and the same types as recompute_run's call: one
        # compiled _recompute_flagged (see recompute_run); `accuracy` is control period's only
        _recompute_flagged(lane, live, todo, n, N, j, end, lane_tan, np.bool_(True), np.bool_(False), 0.0, K, rate,
                           max_refine, radius, fine_tab, fine_ready, saved, co, out_refine, out_limited, ptab)
        for f in range(n_f):
            l = flagged[f]
            if live[l] >= 0:
                for k in range(7):  # this run's end is the next one's saved start
                    lane[R_SX + k, l] = lane[R_X + k, l]
        j = end


@njit(cache=True, fastmath=FASTMATH)
def _recompute_flagged(lane, live, flagged, n_f, N, j0, j1, lane_tan, per_step, estimated, accuracy, K, rate,
                       max_refine, radius, fine_tab, fine_ready, saved, co, out_refine, out_limited, ptab):
    """Recompute the run ``j0 .. j1 - 1`` of the ``n_f`` flagged lanes ``flagged[:n_f]`` from their
    saved start states: under control ``step`` (``per_step``) first in lockstep at the uniform
    splits 2, ..., REDO_SPLIT (:func:`_redo_lockstep`; from split 1, the run itself with its
    error estimate, where the run was taken without it: not ``estimated``), then alone
    (:func:`_refine_piece`); under control ``period`` alone (:func:`_refine_period`).

    The trajectory's ``out_refine`` rises to the largest split used and ``out_limited`` is set
    where the test could not be met. A lane that escapes is parked for the rest of the period,
    ``live[l]`` becomes -1 and row R_TIN holds the time into the period of the escape (the
    caller records it after the period)."""
    if not fine_ready[0]:  # the refinement table, filled when the group first needs it
        for q in range(2 * FINE * N + 1):
            fine_tab[q] = math.cos(math.pi * q / (FINE * N))
        fine_ready[0] = True
    if per_step:
        m = 2 if estimated else 1
        for f in range(n_f):  # the first split of each: its own run's numbers ask for it, or the run again (1)
            l = flagged[f]
            # not the flag pass's 1.0 alone: _recompute_pieces's runs after the first hold the last one's
            lane[R_FLAG, l] = _next_split(lane, l, 1, K) if estimated else 1.0
        while n_f > 0 and m <= REDO_SPLIT and m <= max_refine:
            if lane_tan == 0:
                n_f = _redo_plain_lockstep(lane, flagged, n_f, ptab, fine_tab, m, j0, j1, K, rate, radius, live,
                                           out_refine)
            elif lane_tan == 1:
                n_f = _redo_t1_lockstep(lane, flagged, n_f, ptab, fine_tab, m, j0, j1, K, rate, radius, live,
                                        out_refine)
            else:
                n_f = _redo_t2_lockstep(lane, flagged, n_f, ptab, fine_tab, m, j0, j1, K, rate, radius, live,
                                        out_refine)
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
            park(lane, l)
            fill_step_rows(lane, l)  # the step loops' rows too: a parked lane stays exactly 0
        else:
            for k in range(7 if lane_tan > 0 else 2):  # without tangents only x, v were saved and changed
                lane[R_X + k, l] = saved[k]

