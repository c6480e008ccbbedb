"""Adaptive-duration lockstep integration: each trajectory runs as long as its outcome needs.

A group of trajectories sharing a step count N (as in :mod:`.fixed_runner`) runs in two lockstep
lane sets of :data:`~.lanes.LANES` lanes:

* the *transient* set integrates the state only (the cheap RK4 loop) and runs the settling
  tests of :mod:`.settle` after every period;
* the *averaging* set integrates the state with its tangent vectors: ``warmup_periods`` to
  align them, then the averaging window, which stops by :mod:`.settle`'s rules.

A trajectory that settles leaves its transient lane for a queue of the averaging set; one whose
window fails its check goes back to a queue of the transient set. A free lane takes the next
queued (or not yet started) trajectory, so both sets stay full while work remains. Scheduling:
a full averaging set steps first; otherwise the transient set steps while it has trajectories;
the averaging set drains last. Only the order of work depends on the schedule, never a result:
every lane runs the same vector code on its own coefficients, a trajectory enters a lane at a
period boundary (where every forcing phase restarts at 0), its tests read only its own samples,
and the accuracy control (:func:`.step_control.end_piece` and :func:`.step_control.recompute_run`
after each run of steps, either ``step_control``, shared with the fixed-window runner) treats each
lane alone. So a trajectory's result is the
same, bit for bit, whatever its lane, its batch or its neighbours.

DESIGN CHOICE: two sets instead of one whose lanes switch tangents on and off. A lockstep loop
runs one code path for all its lanes, so one set would integrate the tangent vectors of every
lane whenever one lane needed them: the 2-tangent step costs about 3x the state-only step
(benchmarks/kernels.py, plain vs lle modes), and transients are the longer part of the work.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._numba_setup import FASTMATH  # (also the vector width; must run before the first compile)
from .lanes import (
    LANES, N_LANE_ROWS, STEP_WIDTHS, R_DSUM, R_EM, R_H, R_H6, R_HH, R_RUNS, R_T, R_TIN, R_U1, R_U2, R_V, R_W1, R_W2,
    R_X, park, reset_tangents,
)
from .period_runner import run_period
from .step_control import FINE, PIECE, REDO_SPLIT, accuracy_constant
from .settle import CONTRACTION_RATIO, contracting, ks_agree, ks_critical, recurrence, ring_copy, ring_length
from .types import Outcome

__all__ = ["integrate_adaptive"]

_O_ESC = int(Outcome.ESCAPED)
_O_PER = int(Outcome.PERIODIC)
_O_APER = int(Outcome.APERIODIC)
_O_UNS = int(Outcome.UNSETTLED)
R_LOG1, R_LOG2 = 21, 22


@njit
def _load(lane, l, i, co_all, T_all, N, x, v):
    for k in range(8):
        lane[R_EM + k, l] = co_all[k, i]
    lane[R_T, l] = T_all[i]
    h = T_all[i] / N
    lane[R_H, l] = h
    lane[R_HH, l] = 0.5 * h
    lane[R_H6, l] = h / 6.0
    lane[R_X, l] = x
    lane[R_V, l] = v
    reset_tangents(lane, l)
    lane[R_LOG1, l] = 0.0
    lane[R_LOG2, l] = 0.0


# Integer rows of the transient set's per-lane table
TI_TRAJ, TI_EL, TI_CNT, TI_NOAP = 0, 1, 2, 3
_TI_ROWS = 4
# Integer rows of the averaging set's per-lane table
AI_TRAJ, AI_EL, AI_CNT, AI_Q, AI_WARM, AI_BC, AI_NB, AI_KIND, AI_PER, AI_MINW, AI_FLOQ, AI_WUSED, AI_CIN = range(13)
_AI_ROWS = 13
# Float rows of the averaging set's per-lane table
AF_BLOG, AF_MEAN, AF_M2, AF_LSC, AF_DS0, AF_S1, AF_S2 = range(7)
_AF_ROWS = 7


@njit
def _live(live, traj_row, idx):
    """Each lane's output row (-1 for a free lane) from its trajectory's position in ``idx``."""
    for l in range(LANES):
        j = traj_row[l]
        live[l] = idx[j] if j >= 0 else -1


@njit
def _move(src, dst, lane, ints, flts, rings):
    """Move lane ``src``'s whole state to the free lane ``dst`` (numbers are copied, not changed)."""
    for r in range(lane.shape[0]):
        if r != R_RUNS:  # the set's own row, not the lane's
            lane[r, dst] = lane[r, src]
    for r in range(ints.shape[0]):
        ints[r, dst] = ints[r, src]
    for r in range(flts.shape[0]):
        flts[r, dst] = flts[r, src]
    for ring in rings:
        for k in range(ring.shape[1]):
            ring[dst, k] = ring[src, k]
    ints[0, src] = -1
    park(lane, src)


@njit
def _compact(lane, ints, flts, rings):
    """The width the set steps at (np.int64): the smallest of :data:`.lanes.STEP_WIDTHS` that
    holds its active lanes (ints[0] >= 0), after moving those above it into free lanes below."""
    n_act = 0
    for l in range(LANES):
        if ints[0, l] >= 0:
            n_act += 1
    width = np.int64(LANES)
    for w in STEP_WIDTHS:
        if n_act <= w:
            width = np.int64(w)
    free = 0
    for l in range(width, LANES):
        if ints[0, l] < 0:
            continue
        while ints[0, free] >= 0:
            free += 1
        _move(l, free, lane, ints, flts, rings)
    return width


@njit
def _renormalise(lane, l, ntan):
    """Gram-Schmidt of lane ``l``'s tangent vectors; returns their norms before (n1, n2)."""
    u1 = lane[R_U1, l]
    w1 = lane[R_W1, l]
    n1 = math.sqrt(u1 * u1 + w1 * w1)
    u1 /= n1
    w1 /= n1
    lane[R_U1, l] = u1
    lane[R_W1, l] = w1
    n2 = 1.0
    if ntan > 1:
        u2 = lane[R_U2, l]
        w2 = lane[R_W2, l]
        for _ in range(2):  # Gram-Schmidt twice: exact orthogonality ("twice is enough")
            dot = u2 * u1 + w2 * w1
            u2 -= dot * u1
            w2 -= dot * w1
        n2 = math.sqrt(u2 * u2 + w2 * w2)
        lane[R_U2, l] = u2 / n2
        lane[R_W2, l] = w2 / n2
    return n1, n2


@njit
def _newton_cycle(cz, cphi, l, p, out_cycle, i, ptol):
    """The cycle's points by one Newton step of the period map (shooting with the monodromy the
    tangent vectors give), written to ``out_cycle[i, :p]`` in time order.

    For each divisor d of p, smallest first: e0 = -(I - Phi_d)^-1 (z_d - z_0), and the corrected
    states z*_k = z_k - Phi_k e0 (k = 1..p; z_k the cycle's strobe states, Phi_k the tangent
    matrix after k periods). The first d whose corrected states repeat every d periods within
    ``ptol`` * (1 + size) gives them (``scan`` then reduces the period to d); d = p always does,
    unless I - Phi_p is singular (a multiplier near 1): then the raw states.

    DESIGN CHOICE: the transient ends once the orbit is within 100 tolerances of its cycle
    (:mod:`.settle`); the Newton step puts the cycle's points far closer (its error is quadratic
    in the distance), which is what attractors are matched on, without waiting for a slowly
    attracting orbit (contraction 0.998 per period on the README example) to get there. The
    divisors come first because a focus whose rotation is near 1/4 per period repeats after 4
    periods long before it repeats after 1: the period-4 monodromy is then near the identity
    (its Newton step ill-conditioned), the period-1 one is not; on the README example two
    such points were labelled period 4 that a 5000-period run finds period 1."""
    for d in range(1, p + 1):
        if p % d != 0:
            continue
        m11 = cphi[l, 4 * d]
        m21 = cphi[l, 4 * d + 1]
        m12 = cphi[l, 4 * d + 2]
        m22 = cphi[l, 4 * d + 3]
        dx = cz[l, 2 * d] - cz[l, 0]
        dv = cz[l, 2 * d + 1] - cz[l, 1]
        a = 1.0 - m11
        b = -m12
        c = -m21
        dd = 1.0 - m22
        det = a * dd - b * c
        ok = abs(det) > 1e-12 and det == det
        ex = 0.0
        ev = 0.0
        if ok:
            ex = -(dd * dx - b * dv) / det
            ev = -(-c * dx + a * dv) / det
        size = 0.0
        for k in range(1, p + 1):
            x = cz[l, 2 * k]
            v = cz[l, 2 * k + 1]
            if ok:
                x -= cphi[l, 4 * k] * ex + cphi[l, 4 * k + 2] * ev
                v -= cphi[l, 4 * k + 1] * ex + cphi[l, 4 * k + 3] * ev
            out_cycle[i, k - 1, 0] = x
            out_cycle[i, k - 1, 1] = v
            size = max(size, max(abs(x), abs(v)))
        if d == p:
            return
        tol = ptol * (1.0 + size)
        rep = ok
        for k in range(d, p):
            if not (abs(out_cycle[i, k, 0] - out_cycle[i, k - d, 0]) <= tol
                    and abs(out_cycle[i, k, 1] - out_cycle[i, k - d, 1]) <= tol):
                rep = False
                break
        if rep:
            return


@njit
def _record_escape(i, t_escape, periods, out_tesc, out_outcome, out_total, out_x, out_v, out_tail, out_cycle):
    """Trajectory ``i`` escaped at time ``t_escape`` during period ``periods``: its outputs say so."""
    out_tesc[i] = t_escape
    out_outcome[i] = _O_ESC
    out_total[i] = periods
    out_x[i, :] = np.nan
    out_v[i, :] = np.nan
    out_tail[i, :, :] = np.nan
    out_cycle[i, :, :] = np.nan


@njit
def _clear(i, out_l1, out_l2, out_div, out_se, out_period, out_transient, out_window):
    out_l1[i] = np.nan
    out_l2[i] = np.nan
    out_div[i] = np.nan
    out_se[i] = np.nan
    out_period[i] = 0
    out_transient[i] = 0
    out_window[i] = 0


@njit
def _floquet(u1, w1, u2, w2, logscale, logdet, pT):
    """Floquet exponents (1/time) of one cycle of duration ``pT`` from its monodromy matrix
    M = exp(logscale) * [[u1, u2], [w1, w2]] with log det M = ``logdet``: the larger from the
    eigenvalue of larger modulus (both log|det|/2 for a complex pair), the other from the
    determinant (exact, however ill-conditioned the columns are)."""
    tr = u1 + w2
    det_s = math.exp(logdet - 2.0 * logscale)
    disc = tr * tr - 4.0 * det_s
    l1 = 0.5 * logdet
    if disc >= 0.0:
        lam = 0.5 * (tr + math.copysign(math.sqrt(disc), tr))
        if lam != 0.0:
            l1 = math.log(abs(lam)) + logscale
    return l1 / pT, (logdet - l1) / pT


@njit
def _on_target(tgt, tgt_p, i, x, v, tol):
    """Whether the state (x, v) is within ``tol`` in x and in v of one of trajectory ``i``'s
    ``tgt_p[i]`` target points ``tgt[i, :p]`` (False where it has none)."""
    for k in range(tgt_p[i]):
        if abs(x - tgt[i, k, 0]) < tol and abs(v - tgt[i, k, 1]) < tol:
            return True
    return False


@njit
def _step_set(lane, ints, flts, rings, live, idx, mode, work, w, N, ctab, per_step, accuracy, K, max_refine, radius,
              fine_tab, fine_ready, saved, co, out_refine, out_limited, flagged, ptab, no_dense_idx, no_dense):
    """One period of a lane set (``lane``, its integer rows ``ints``, float rows ``flts``, rings),
    over as few lanes as hold its active ones (:func:`_compact`), counted in ``work[w]`` (all
    lanes) or ``work[w + 1]`` (narrowed); ``live`` is filled with each lane's output row first."""
    width = _compact(lane, ints, flts, rings)
    work[w + 1 if width < LANES else w] += 1
    _live(live, ints[0], idx)
    zero = np.int64(0)  # no dense output; np.int64, not a literal 0 (step_control.recompute_run)
    run_period(lane, live, mode, width, N, ctab, per_step, accuracy, K, max_refine, radius, fine_tab, fine_ready,
               saved, co, out_refine, out_limited, flagged, ptab, zero, no_dense_idx, zero, no_dense)


@njit
def _stop_at_target(i, periods, lane, ints, l, out_stop, out_outcome, out_total):
    """Trajectory ``i`` (in lane ``l`` of a set: its state ``lane``, its integer rows ``ints``,
    row 0 the trajectory) reached its target after ``periods`` periods: it stops, periodic, and
    its lane is freed (the caller gives it its target's outputs)."""
    out_stop[i] = periods
    out_outcome[i] = _O_PER
    out_total[i] = periods
    park(lane, l)
    ints[0, l] = -1


#: The queues' scalar state, one int64 array that the phases advance: the transient queue's
#: head and length, the averaging queue's, and the next trajectory not yet started.
Q_T_HEAD, Q_T_LEN, Q_A_HEAD, Q_A_LEN, Q_NEW = range(5)


@njit
def _fill_lanes(idx, co_all, T_all, x0_all, v0_all, N, mode, warm_len, tset, aset, hand, queues, target, settle,
                window, ends):
    """Phase 1 of a round: every free lane takes work, lowest lane first. The transient set from
    its queue (trajectories whose window check failed, chaotic candidates confirming), then the
    trajectories not yet started; the averaging set from its queue (trajectories that settled),
    each with its window's minimum length (by how it settled) and, without warm-up, its
    outputs cleared. Bundles as in :func:`_run_adaptive_group`."""
    tl, ti, _, _ = tset
    al, ai, af, _, _, _, _, a_cz, _ = aset
    hx, hv, hel, hkind, hper, hnoap, _ = hand
    qa, qt, qs = queues
    targets, _, tgt_p, _, _ = target
    W, _, cycles, _, _, _, _, _ = settle
    _, _, min_base, _, n_samples, _, max_window = window
    out_x, out_v, out_tail, out_cycle = ends
    ng = idx.shape[0]
    qt_head, qt_len, qa_head, qa_len, next_new = qs[Q_T_HEAD], qs[Q_T_LEN], qs[Q_A_HEAD], qs[Q_A_LEN], qs[Q_NEW]
    for l in range(LANES):
        if ti[TI_TRAJ, l] >= 0:
            continue
        if qt_len > 0:
            j = qt[qt_head]
            qt_head = (qt_head + 1) % ng
            qt_len -= 1
            xs = hx[j]
            vs = hv[j]
            el = hel[j]
        elif next_new < ng:
            j = next_new
            next_new += 1
            if targets and tgt_p[idx[j]] > 0:
                # a twin with a target settles by recurrence only (no stationarity test): its
                # aperiodic window would tell no more than an unsettled label (the point is
                # periodic: either flags it), and on Fig. 15 such windows were foci being
                # approached, their 256 periods with tangents most of the twins' cost
                hnoap[j] = 1
            xs = x0_all[idx[j]]
            vs = v0_all[idx[j]]
            el = 0
        else:
            break
        _load(tl, l, idx[j], co_all, T_all, N, xs, vs)
        ti[TI_TRAJ, l] = j
        ti[TI_EL, l] = el
        ti[TI_CNT, l] = 0
        ti[TI_NOAP, l] = hnoap[j]
    for l in range(LANES):
        if ai[AI_TRAJ, l] >= 0:
            continue
        if qa_len == 0:
            break
        j = qa[qa_head]
        qa_head = (qa_head + 1) % ng
        qa_len -= 1
        i = idx[j]
        _load(al, l, i, co_all, T_all, N, hx[j], hv[j])
        for r in range(_AI_ROWS):
            ai[r, l] = 0
        for r in range(_AF_ROWS):
            af[r, l] = 0.0
        ai[AI_TRAJ, l] = j
        ai[AI_EL, l] = hel[j]
        ai[AI_KIND, l] = hkind[j]
        ai[AI_PER, l] = hper[j]
        floq = hkind[j] == _O_PER and mode == 2
        ai[AI_FLOQ, l] = 1 if floq else 0
        ai[AI_WARM, l] = 0 if floq else warm_len
        ai[AI_WUSED, l] = ai[AI_WARM, l]
        a_cz[l, 0] = hx[j]
        a_cz[l, 1] = hv[j]
        if hkind[j] == _O_UNS:
            mw = max_window
        elif hkind[j] == _O_PER:
            # per-cycle Floquet estimates: 5 of them, and C + 1 cycles for the recurrence recheck
            mw = max(n_samples, (cycles + 1) * hper[j], 5 * hper[j])
        else:
            mw = max(min_base, 4 * W)
        ai[AI_MINW, l] = min(mw, max_window)
        if ai[AI_WARM, l] == 0:
            out_x[i, :] = np.nan
            out_v[i, :] = np.nan
            out_tail[i, :, :] = np.nan
            out_cycle[i, :, :] = np.nan
    qs[Q_T_HEAD], qs[Q_T_LEN], qs[Q_A_HEAD], qs[Q_A_LEN], qs[Q_NEW] = qt_head, qt_len, qa_head, qa_len, next_new


@njit
def _after_transient_period(idx, tset, hand, queues, target, settle, tmps, ends, rates, verdict):
    """Phase 2: after a period of the transient set, each lane's trajectory: recorded where it
    escaped, stopped where it reached its target (twins), its strobe point kept; settled by
    recurrence (periodic) or by stationarity (two windows' distributions agree: aperiodic), or
    unsettled after ``max_transient`` periods, it goes to the averaging queue. A chaotic
    candidate confirming (no stationarity test) ends after ``confirm`` periods or turns periodic."""
    tl, ti, t_rx, t_rv = tset
    hx, hv, hel, hkind, hper, _, hconf = hand
    qa, _, qs = queues
    qa_head, qa_len = qs[Q_A_HEAD], qs[Q_A_LEN]
    targets, tgt, tgt_p, tgt_tol, tgt_far = target
    W, ks_crit, cycles, max_period, ptol, mask, confirm, max_transient = settle
    out_x, out_v, out_tail, out_cycle = ends
    out_l1, out_l2, out_div, out_se = rates
    out_tesc, out_outcome, out_period, out_transient, out_window, out_total, out_stop = verdict
    tmp_a, tmp_b, tmp_c, tmp_d, tmp_e, tmp_f = tmps
    ng = idx.shape[0]
    for l in range(LANES):
        j = ti[TI_TRAJ, l]
        if j < 0:
            continue
        i = idx[j]
        t_in = tl[R_TIN, l]
        if t_in == t_in:  # escaped in this period
            if hconf[j] == 1:  # a chaotic transient after all: its window's numbers go
                _clear(i, out_l1, out_l2, out_div, out_se, out_period, out_transient, out_window)
            _record_escape(i, ti[TI_EL, l] * tl[R_T, l] + t_in, ti[TI_EL, l] + 1, out_tesc, out_outcome,
                           out_total, out_x, out_v, out_tail, out_cycle)
            park(tl, l)
            ti[TI_TRAJ, l] = -1
            continue
        ti[TI_EL, l] += 1
        if targets and _on_target(tgt, tgt_p, i, tl[R_X, l], tl[R_V, l], tgt_tol):
            _stop_at_target(i, ti[TI_EL, l], tl, ti, l, out_stop, out_outcome, out_total)
            continue
        pos = ti[TI_CNT, l] & mask
        t_rx[l, pos] = tl[R_X, l]
        t_rv[l, pos] = tl[R_V, l]
        ti[TI_CNT, l] += 1
        c = ti[TI_CNT, l]
        kind = 0
        p = recurrence(t_rx, t_rv, l, c, mask, max_period, cycles, ptol, False, True)
        if p > 0:
            kind = _O_PER
        elif p == 0 and ti[TI_NOAP, l] == 0 and c >= 2 * W and c % W == 0:
            ring_copy(tmp_a, t_rx, l, c - 2 * W, W, mask)
            ring_copy(tmp_b, t_rx, l, c - W, W, mask)
            ring_copy(tmp_c, t_rv, l, c - 2 * W, W, mask)
            ring_copy(tmp_d, t_rv, l, c - W, W, mask)
            if ks_agree(tmp_a, tmp_b, tmp_c, tmp_d, W, ks_crit, tmp_e, tmp_f):
                kind = _O_APER
        if hconf[j] == 1:
            if kind == _O_PER:
                hconf[j] = 0  # it left the chaotic set for a cycle: averaged anew
            elif ti[TI_EL, l] >= confirm:
                out_total[i] = ti[TI_EL, l]  # confirmed: its window's numbers stand
                park(tl, l)
                ti[TI_TRAJ, l] = -1
                continue
            else:
                continue
        if kind == 0 and ti[TI_EL, l] >= max_transient:
            kind = _O_UNS
        if (kind == _O_PER and targets and p == tgt_p[i]
                and _on_target(tgt, tgt_p, i, tl[R_X, l], tl[R_V, l], tgt_far[i])):
            # settled, by the test that ends a point's transient, on a cycle of its
            # target's period, within the distance that test allows of the target
            _stop_at_target(i, ti[TI_EL, l], tl, ti, l, out_stop, out_outcome, out_total)
            continue
        if kind != 0:
            hx[j] = tl[R_X, l]
            hv[j] = tl[R_V, l]
            hel[j] = ti[TI_EL, l]
            hkind[j] = kind
            hper[j] = p if p > 0 else 0
            qa[(qa_head + qa_len) % ng] = j
            qa_len += 1
            park(tl, l)
            ti[TI_TRAJ, l] = -1
    qs[Q_A_LEN] = qa_len


@njit
def _after_averaging_period(idx, ntan, mode, aset, hand, queues, target, settle, window, tmps, ends, rates,
                            verdict):
    """Phase 3: after a period of the averaging set, each lane's trajectory: recorded where it
    escaped, stopped at its target; its warm-up counted down, else its window sample taken and
    its exponent estimate advanced (per-cycle Floquet estimates for a periodic orbit, blocks of
    ``L`` periods otherwise); at its stop (window full, or the standard error met) the window
    is checked: accepted, its outputs are written (a chaotic candidate goes on confirming in
    the transient set), refused, it goes back to the transient queue."""
    al, ai, af, a_rx, a_rv, a_fx, a_fv, a_cz, a_cphi = aset
    hx, hv, hel, _, _, hnoap, hconf = hand
    _, qt, qs = queues
    qt_head, qt_len = qs[Q_T_HEAD], qs[Q_T_LEN]
    targets, tgt, tgt_p, tgt_tol, _ = target
    W, ks_crit, cycles, max_period, ptol, mask, confirm, max_transient = settle
    L, se_target, _, renorm, n_samples, n_tail, max_window = window
    _, tmp_b, _, tmp_d, tmp_e, tmp_f = tmps
    out_x, out_v, out_tail, out_cycle = ends
    out_l1, out_l2, out_div, out_se = rates
    out_tesc, out_outcome, out_period, out_transient, out_window, out_total, out_stop = verdict
    ng = idx.shape[0]
    for l in range(LANES):
        j = ai[AI_TRAJ, l]
        if j < 0:
            continue
        T = al[R_T, l]
        i = idx[j]
        t_in = al[R_TIN, l]
        if t_in == t_in:  # escaped in this period
            _record_escape(i, ai[AI_EL, l] * T + t_in, ai[AI_EL, l] + 1, out_tesc, out_outcome, out_total,
                           out_x, out_v, out_tail, out_cycle)
            park(al, l)
            ai[AI_TRAJ, l] = -1
            continue
        ai[AI_EL, l] += 1
        xn = al[R_X, l]
        vn = al[R_V, l]
        if targets and _on_target(tgt, tgt_p, i, xn, vn, tgt_tol):
            _stop_at_target(i, ai[AI_EL, l], al, ai, l, out_stop, out_outcome, out_total)
            continue
        pos = ai[AI_CNT, l] & mask
        a_rx[l, pos] = xn
        a_rv[l, pos] = vn
        ai[AI_CNT, l] += 1
        if ai[AI_WARM, l] > 0:
            ai[AI_WARM, l] -= 1
            _renormalise(al, l, mode)
            if ai[AI_WARM, l] == 0:  # the window starts
                al[R_DSUM, l] = 0.0
                al[R_LOG1, l] = 0.0
                al[R_LOG2, l] = 0.0
                out_x[i, :] = np.nan
                out_v[i, :] = np.nan
                out_tail[i, :, :] = np.nan
                out_cycle[i, :, :] = np.nan
            continue
        ai[AI_Q, l] += 1
        q = ai[AI_Q, l]
        out_x[i, (q - 1) % n_samples] = xn
        out_v[i, (q - 1) % n_samples] = vn
        out_tail[i, (q - 1) % n_tail, 0] = xn
        out_tail[i, (q - 1) % n_tail, 1] = vn
        if q <= W:
            a_fx[l, q - 1] = xn
            a_fv[l, q - 1] = vn
        last = q >= max_window
        floq = ai[AI_FLOQ, l] == 1
        if floq:
            # DESIGN CHOICE: a periodic orbit's exponents are its Floquet exponents, from the
            # monodromy matrix of each cycle (tangent vectors reset to the identity at the cycle
            # start, scaled together each period, log|det| = the integral of the divergence).
            # Gram-Schmidt averages converge slowly where the multipliers are a complex pair
            # (a focus of the period map, common at this model's weak damping): at the README
            # quickstart's F = 2.7 their block standard error was 0.0028 after 300 periods,
            # lle -0.0009 against the Floquet exponent -0.0014; per-cycle estimates agree
            # to 1e-9 within a few cycles.
            sc = max(max(abs(al[R_U1, l]), abs(al[R_W1, l])), max(abs(al[R_U2, l]), abs(al[R_W2, l])))
            if sc > 0.0 and sc == sc:
                al[R_U1, l] /= sc
                al[R_W1, l] /= sc
                al[R_U2, l] /= sc
                al[R_W2, l] /= sc
                af[AF_LSC, l] += math.log(sc)
            ai[AI_CIN, l] += 1
            k = ai[AI_CIN, l]
            es = math.exp(af[AF_LSC, l])
            a_cz[l, 2 * k] = xn
            a_cz[l, 2 * k + 1] = vn
            a_cphi[l, 4 * k] = al[R_U1, l] * es
            a_cphi[l, 4 * k + 1] = al[R_W1, l] * es
            a_cphi[l, 4 * k + 2] = al[R_U2, l] * es
            a_cphi[l, 4 * k + 3] = al[R_W2, l] * es
            block_end = k == ai[AI_PER, l]
            if block_end:
                _newton_cycle(a_cz, a_cphi, l, k, out_cycle, i, ptol)
                logdet = al[R_DSUM, l] - af[AF_DS0, l]
                f1, f2 = _floquet(al[R_U1, l], al[R_W1, l], al[R_U2, l], al[R_W2, l], af[AF_LSC, l], logdet,
                                  ai[AI_PER, l] * T)
                ai[AI_NB, l] += 1
                d = f1 - af[AF_MEAN, l]
                af[AF_MEAN, l] += d / ai[AI_NB, l]
                af[AF_M2, l] += d * (f1 - af[AF_MEAN, l])
                af[AF_S1, l] += f1
                af[AF_S2, l] += f2
                al[R_U1, l] = 1.0
                al[R_W1, l] = 0.0
                al[R_U2, l] = 0.0
                al[R_W2, l] = 1.0
                af[AF_LSC, l] = 0.0
                af[AF_DS0, l] = al[R_DSUM, l]
                a_cz[l, 0] = xn
                a_cz[l, 1] = vn
                ai[AI_CIN, l] = 0
        else:
            ai[AI_BC, l] += 1
            block_end = ai[AI_BC, l] == L
            if ntan > 0 and (q % renorm == 0 or block_end or last):
                n1, n2 = _renormalise(al, l, mode)
                lg = math.log(n1)
                af[AF_BLOG, l] += lg
                al[R_LOG1, l] += lg
                al[R_LOG2, l] += math.log(n2)
            if block_end:
                rate = af[AF_BLOG, l] / (L * T)
                ai[AI_NB, l] += 1
                d = rate - af[AF_MEAN, l]
                af[AF_MEAN, l] += d / ai[AI_NB, l]
                af[AF_M2, l] += d * (rate - af[AF_MEAN, l])
                af[AF_BLOG, l] = 0.0
                ai[AI_BC, l] = 0
        nb = ai[AI_NB, l]
        se = math.sqrt(af[AF_M2, l] / (nb - 1) / nb) if nb >= 2 else np.nan
        stop = last
        # an aperiodic window whose orbit turned periodic ends at the next block end: its
        # check would send it back to the transient anyway
        if (not stop and block_end and ai[AI_KIND, l] == _O_APER
                and recurrence(a_rx, a_rv, l, ai[AI_CNT, l], mask, max_period, cycles, ptol, True, False) > 0):
            stop = True
        if not stop and block_end and q >= ai[AI_MINW, l]:
            if ntan == 0:
                stop = True
            elif ai[AI_KIND, l] != _O_UNS and se <= se_target:
                stop = True
        if not stop:
            continue
        window = q * T
        if floq:
            lle = af[AF_S1, l] / nb if nb > 0 else np.nan
        else:
            lle = al[R_LOG1, l] / window if ntan > 0 else np.nan
        kind = ai[AI_KIND, l]
        accept = True
        noap = False
        per = ai[AI_PER, l]
        c = ai[AI_CNT, l]
        if kind == _O_PER:
            per = recurrence(a_rx, a_rv, l, c, mask, max_period, cycles, ptol, True, False)
            accept = per > 0
        elif kind == _O_APER:
            if recurrence(a_rx, a_rv, l, c, mask, max_period, cycles, ptol, True, False) > 0:
                accept = False
            else:
                if q >= 2 * W:
                    ring_copy(tmp_b, a_rx, l, c - W, W, mask)
                    ring_copy(tmp_d, a_rv, l, c - W, W, mask)
                    if not ks_agree(a_fx[l], tmp_b, a_fv[l], tmp_d, W, ks_crit, tmp_e, tmp_f):
                        accept = False
                if accept and ntan > 0 and nb >= 2 and lle + 3.0 * se < 0.0:
                    accept = False
                    noap = True
                if (accept and q >= 2 * W and not (ntan > 0 and nb >= 2 and lle - 3.0 * se > 0.0)
                        and contracting(a_fx, a_fv, a_rx, a_rv, l, c, W, mask, max_period, CONTRACTION_RATIO)):
                    # DESIGN CHOICE: a torus candidate whose recurrence residuals shrink over the
                    # window is a focus of the period map being approached, not a torus. Its
                    # Gram-Schmidt exponent converges too slowly to say so (complex multipliers):
                    # on the README example 43 of 1800 points were labelled quasi-periodic that a
                    # 5000-period run finds periodic.
                    accept = False
                    noap = True
        if not accept and ai[AI_EL, l] < max_transient:
            hx[j] = xn
            hv[j] = vn
            hel[j] = ai[AI_EL, l]
            if noap:
                hnoap[j] = 1
            qt[(qt_head + qt_len) % ng] = j
            qt_len += 1
            park(al, l)
            ai[AI_TRAJ, l] = -1
            continue
        outcome = kind if accept else _O_UNS
        out_outcome[i] = outcome
        out_period[i] = per if outcome == _O_PER else 0
        out_l1[i] = lle
        out_se[i] = se if ntan > 0 else np.nan
        if floq:
            out_l2[i] = af[AF_S2, l] / nb if nb > 0 and ntan > 1 else np.nan
        else:
            out_l2[i] = al[R_LOG2, l] / window if ntan > 1 else np.nan
        out_div[i] = al[R_DSUM, l] / window if ntan > 1 else np.nan
        out_transient[i] = ai[AI_EL, l] - q - ai[AI_WUSED, l]
        out_window[i] = q
        out_total[i] = ai[AI_EL, l]
        park(al, l)
        ai[AI_TRAJ, l] = -1
        if outcome == _O_APER and ntan > 0 and nb >= 2 and lle - 3.0 * se > 0.0 and ai[AI_EL, l] < confirm:
            # DESIGN CHOICE: a positive exponent on a bounded stationary orbit may be a chaotic
            # transient (../shared/notes/attractors.md). At Fig. 15's parameters all 42 of 1600
            # points labelled chaotic after 428 periods were: they fell onto the period-4 orbit
            # or escaped between 464 and 989 periods. So a chaotic candidate keeps running
            # (state only, in the transient set, no new stationarity test) until
            # chaos_confirm_periods: an escape or a recurrence replaces its label.
            hx[j] = xn
            hv[j] = vn
            hel[j] = ai[AI_EL, l]
            hnoap[j] = 1
            hconf[j] = 1
            qt[(qt_head + qt_len) % ng] = j
            qt_len += 1
    qs[Q_T_LEN] = qt_len


@njit(cache=True, nogil=True, fastmath=FASTMATH)
def _run_adaptive_group(
    idx, co_all, T_all, x0_all, v0_all, N, ntan, n_warm, max_transient, max_window, n_samples, n_tail,
    W, ks_crit, cycles, max_period, ptol, L, se_target, min_base, renorm, per_step, accuracy, K, max_refine, radius, rb,
    confirm, tgt, tgt_p, tgt_tol, tgt_far,
    out_x, out_v, out_tail, out_cycle, out_l1, out_l2, out_div, out_se, out_tesc, out_refine, out_limited,
    out_outcome, out_period, out_transient, out_window, out_total, out_stop, work,
):
    ng = idx.shape[0]
    # targets (sensitivity twins): a trajectory whose strobe state comes within tgt_tol of one of
    # its target cycle's points stops there (out_stop = the periods run); none where tgt_p is empty
    targets = tgt_p.shape[0] > 0
    mode = 0 if ntan == 0 else 2  # one tangent vector runs the two-vector loop (fewer loops to compile)
    ctab = np.empty(2 * N + 1)
    for j in range(2 * N + 1):
        ctab[j] = math.cos(math.pi * j / N)
    fine_tab = np.empty(2 * FINE * N + 1)
    fine_ready = np.zeros(1, dtype=np.bool_)
    mask = rb - 1
    saved = np.empty(7)
    co = np.empty(8)
    flagged = np.empty(LANES, dtype=np.int64)
    ptab = np.empty(2 * REDO_SPLIT * PIECE + 1)  # work buffers of the accuracy control (step_control.recompute_run)
    live = np.full(LANES, -1, dtype=np.int64)
    no_dense_idx = np.empty(0, dtype=np.int64)  # run_period's dense output, unused here
    no_dense = np.empty((0, 0, 2))
    # DESIGN CHOICE: integers passed to compiled callees as np.int64, not as literals: a literal
    # argument (0) makes numba compile a specialisation of the callee for its literal type
    # beside the int64 one (run_period twice: tens of seconds of a fresh start, issue 20)
    zero = np.int64(0)
    tmp_a = np.empty(W)
    tmp_b = np.empty(W)
    tmp_c = np.empty(W)
    tmp_d = np.empty(W)
    tmp_e = np.empty(W)
    tmp_f = np.empty(W)
    # hand-off between the sets, per trajectory of the group (position in idx)
    hx = np.zeros(ng)
    hv = np.zeros(ng)
    hel = np.zeros(ng, dtype=np.int64)
    hkind = np.zeros(ng, dtype=np.int64)
    hper = np.zeros(ng, dtype=np.int64)
    hnoap = np.zeros(ng, dtype=np.int64)
    hconf = np.zeros(ng, dtype=np.int64)  # a chaotic candidate confirming it is no transient
    qa = np.empty(max(ng, 1), dtype=np.int64)  # FIFO rings: each trajectory is in at most one place
    qt = np.empty(max(ng, 1), dtype=np.int64)
    qs = np.zeros(5, dtype=np.int64)  # their heads and lengths, the next new trajectory (Q_*)
    # the transient set
    tl = np.zeros((N_LANE_ROWS, LANES))
    tl[R_RUNS] = 1.0  # the first period's runs with the error estimate (step_control.needs_estimate)
    ti = np.zeros((_TI_ROWS, LANES), dtype=np.int64)
    tf = np.zeros((1, LANES))
    ti[TI_TRAJ, :] = -1
    t_rx = np.zeros((LANES, rb))
    t_rv = np.zeros((LANES, rb))
    t_rings = (t_rx, t_rv)
    # the averaging set
    al = np.zeros((N_LANE_ROWS, LANES))
    al[R_RUNS] = 1.0
    ai = np.zeros((_AI_ROWS, LANES), dtype=np.int64)
    af = np.zeros((_AF_ROWS, LANES))
    ai[AI_TRAJ, :] = -1
    a_rx = np.zeros((LANES, rb))
    a_rv = np.zeros((LANES, rb))
    a_fx = np.zeros((LANES, W))
    a_fv = np.zeros((LANES, W))
    # Floquet mode: the cycle's states (x, v; slot 0 the cycle start) and tangent matrices so far
    a_cz = np.zeros((LANES, 2 * (max_period + 1)))
    a_cphi = np.zeros((LANES, 4 * (max_period + 1)))
    a_rings = (a_rx, a_rv, a_fx, a_fv, a_cz, a_cphi)
    for l in range(LANES):
        park(tl, l)
        park(al, l)
    warm_len = n_warm if ntan > 0 else 0

    # DESIGN CHOICE: the phases take their arrays in bundles (tuples), named once here
    tset = (tl, ti, t_rx, t_rv)
    aset = (al, ai, af, a_rx, a_rv, a_fx, a_fv, a_cz, a_cphi)
    hand = (hx, hv, hel, hkind, hper, hnoap, hconf)
    queues = (qa, qt, qs)
    target = (targets, tgt, tgt_p, tgt_tol, tgt_far)
    settle = (W, ks_crit, cycles, max_period, ptol, mask, confirm, max_transient)  # the settling tests' numbers
    window = (L, se_target, min_base, renorm, n_samples, n_tail, max_window)  # the averaging window's
    tmps = (tmp_a, tmp_b, tmp_c, tmp_d, tmp_e, tmp_f)
    ends = (out_x, out_v, out_tail, out_cycle)  # the outputs by bundle: strobe samples and cycle,
    rates = (out_l1, out_l2, out_div, out_se)  # exponents, and how each run ended
    verdict = (out_tesc, out_outcome, out_period, out_transient, out_window, out_total, out_stop)
    while True:
        _fill_lanes(idx, co_all, T_all, x0_all, v0_all, N, mode, warm_len, tset, aset, hand, queues, target, settle,
                    window, ends)
        nt = 0
        na = 0
        for l in range(LANES):
            if ti[TI_TRAJ, l] >= 0:
                nt += 1
            if ai[AI_TRAJ, l] >= 0:
                na += 1
        if nt == 0 and na == 0:
            break
        # a full averaging set steps first; otherwise the transient set while it has trajectories
        if na == LANES or (nt == 0 and na > 0):
            _step_set(al, ai, af, a_rings, live, idx, mode, work, 2, N, ctab, per_step, accuracy, K, max_refine, radius,
                      fine_tab, fine_ready, saved, co, out_refine, out_limited, flagged, ptab, no_dense_idx, no_dense)
            _after_averaging_period(idx, ntan, mode, aset, hand, queues, target, settle, window, tmps, ends, rates,
                                    verdict)
        else:
            _step_set(tl, ti, tf, t_rings, live, idx, zero, work, 0, N, ctab, per_step, accuracy, K, max_refine, radius,
                      fine_tab, fine_ready, saved, co, out_refine, out_limited, flagged, ptab, no_dense_idx, no_dense)
            _after_transient_period(idx, tset, hand, queues, target, settle, tmps, ends, rates, verdict)


def _chronological(ring: np.ndarray, window: np.ndarray) -> np.ndarray:
    """Rows of circular buffers (sample q of the window at position q % length) in time order,
    oldest first; entries never written (a window shorter than the buffer) stay first, NaN."""
    n, length = ring.shape[:2]
    start = np.mod(window, length)
    cols = (start[:, None] + np.arange(length)[None, :]) % length
    return np.take_along_axis(ring, cols.reshape(cols.shape + (1,) * (ring.ndim - 2)), axis=1)


def integrate_adaptive(
    coefficients: np.ndarray, T: np.ndarray, x0: np.ndarray, v0: np.ndarray, steps: np.ndarray, *,
    tangents: int, options, tail: int, targets: tuple | None = None,
) -> dict[str, np.ndarray]:
    """Integrate ``n`` trajectories with adaptive duration (``options``: a ScanOptions).

    ``coefficients`` (8, n), ``T`` (n,), ``x0``, ``v0`` (n,), ``steps`` (n,) as in
    :func:`.fixed_runner.integrate_groups`; ``tail`` the strobe points kept for attractor
    identification. Returns per trajectory: ``x``, ``v`` (n, samples) the last samples of the
    final averaging window, oldest first; ``tail`` (n, tail, 2) its last ``tail`` strobe points
    (x, v), oldest first (NaN where the window was shorter); ``lle``, ``lle2``, ``div_mean``,
    ``lle_stderr`` (n,) over the window (1/time); ``escape_time`` (n,); ``refinement`` (int32),
    ``limited`` (bool); ``outcome`` (int8, :class:`~.types.Outcome`); ``period`` (int16);
    ``transient_periods``, ``window_periods`` (int32); ``periods_run`` (int64, every period
    integrated, rejected windows included).

    ``targets`` (sensitivity twins, :func:`rayduff_kernels.sensitivity.simulate_twins`):
    ``(cycle, period, tol, far)``, ``cycle`` (n, max_period, 2) and ``period`` (n,) each
    trajectory's target cycle points (period 0: none), ``tol`` a distance in x and in v,
    ``far`` (n,) another. A trajectory with a target settles by recurrence only (no
    stationarity test); one whose strobe state comes within ``tol`` of one of its target's
    points, after any period of its transient or its window, or within ``far`` when it settles
    by recurrence with its target's period, stops there: ``stopped`` (n,) is the periods it ran
    (0 where it did not stop), its ``outcome`` periodic, its ``periods_run`` that count, its
    other outputs unset (the caller gives it its target's). Without targets ``stopped`` is all 0.
    """
    o = options
    n = T.shape[0]
    S = int(o.samples)
    out = {
        "x": np.full((n, S), np.nan),
        "v": np.full((n, S), np.nan),
        "tail": np.full((n, tail, 2), np.nan),
        "cycle": np.full((n, int(o.max_period), 2), np.nan),
        "lle": np.full(n, np.nan),
        "lle2": np.full(n, np.nan),
        "div_mean": np.full(n, np.nan),
        "lle_stderr": np.full(n, np.nan),
        "escape_time": np.full(n, np.nan),
        "refinement": np.ones(n, dtype=np.int32),
        "limited": np.zeros(n, dtype=np.bool_),
        "outcome": np.full(n, _O_UNS, dtype=np.int8),
        "period": np.zeros(n, dtype=np.int16),
        "transient_periods": np.zeros(n, dtype=np.int32),
        "window_periods": np.zeros(n, dtype=np.int32),
        "periods_run": np.zeros(n, dtype=np.int64),
    }
    W = int(o.settle_window)
    crit = ks_critical(o.settle_alpha / 3.0, W, W)
    co = np.ascontiguousarray(coefficients, dtype=np.float64)
    min_base = max(S, 5 * int(o.lle_block_periods))
    work = np.zeros(4, dtype=np.int64)
    out["stopped"] = np.zeros(n, dtype=np.int64)
    if targets is None:
        tgt = np.zeros((0, 1, 2))
        tgt_p = np.zeros(0, dtype=np.int64)
        tgt_tol = 0.0
        tgt_far = np.zeros(0)
    else:
        tgt = np.ascontiguousarray(targets[0], dtype=np.float64)
        tgt_p = np.ascontiguousarray(targets[1], dtype=np.int64)
        tgt_tol = float(targets[2])
        tgt_far = np.ascontiguousarray(targets[3], dtype=np.float64)
        if tgt.shape[0] != n or tgt_p.shape != (n,) or tgt.shape[1] < int(tgt_p.max(initial=0)):
            raise ValueError("targets: cycle (n, >= period, 2) and period (n,) for the n trajectories")
    for N in np.unique(steps):
        idx = np.flatnonzero(steps == N).astype(np.int64)
        _run_adaptive_group(
            idx, co, T, x0, v0, int(N), int(tangents), int(o.warmup_periods), int(o.max_transient_periods),
            int(o.periods), S, int(tail), W, float(crit), int(o.settle_cycles), int(o.max_period),
            float(o.periodic_tol), int(o.lle_block_periods), float(o.lle_stderr_target), int(min_base),
            int(o.renorm_periods), o.step_control == "step", float(o.accuracy), accuracy_constant(o.accuracy), int(o.max_refinement), float(o.escape_radius),
            ring_length(W, int(o.settle_cycles), int(o.max_period)), int(o.chaos_confirm_periods), tgt, tgt_p, tgt_tol,
            tgt_far,
            out["x"], out["v"], out["tail"], out["cycle"], out["lle"], out["lle2"], out["div_mean"], out["lle_stderr"],
            out["escape_time"], out["refinement"], out["limited"], out["outcome"], out["period"],
            out["transient_periods"], out["window_periods"], out["periods_run"], out["stopped"], work,
        )
    w = out["window_periods"].astype(np.int64)
    out["x"] = _chronological(out["x"], w)
    out["v"] = _chronological(out["v"], w)
    out["tail"] = _chronological(out["tail"], w)
    out["work"] = work
    return out

