"""The fixed-window runner: every trajectory the same transient, warm-up and window.

``duration = fixed`` (and the dense output of :mod:`.trajectory`): trajectories sharing a step
count N run in lockstep blocks of :data:`~.lanes.LANES` lanes through all periods
(:func:`.period_runner.run_period`), with tangent vectors during the warm-up and window.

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

from ._numba_setup import FASTMATH
from .lanes import LANES, N_LANE_ROWS, R_AP, R_RUNS, R_TIN
from .period_runner import run_period
from .step_control import FINE, PIECE, REDO_SPLIT, accuracy_constant

__all__ = ["integrate_groups"]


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
    lane = np.empty((N_LANE_ROWS, LANES))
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
    # rows 7-8, 23-33, 36-37: each run's extrema, start state, flag, excess and estimate decisions (run_period)
    ap = lane[R_AP]
    tin = lane[R_TIN]
    g1 = lane[34]
    g2 = lane[35]
    ap[:] = 0.0
    lane[R_RUNS] = 1.0  # the first period's runs with the error estimate (step_control.needs_estimate)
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
    wide = np.int64(LANES)  # run_period's width; not the literal: see step_control.recompute_run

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
