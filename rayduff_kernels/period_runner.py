"""One forcing period of a lane set: the step loops in runs, each run checked by the accuracy control.

Both runners (:mod:`.fixed_runner`, :mod:`.adaptive_runner`) advance their lane sets a period
at a time through :func:`run_period`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ._numba_setup import FASTMATH
from .lanes import (
    LANES, N_LANE_ROWS, N_STEP_ROWS, STEP_WIDTHS, R_RUNS, R_TIN, R_V, R_X, fill_step_rows_of,
)
from .step_control import bound_rate, end_piece, needs_estimate, note_run, recompute_run, run_end, start_piece
from .step_loops import make_steps

__all__ = ["run_period"]

_steps_plain, _steps_t1, _steps_t2 = make_steps(LANES)
# the same loops without the error estimate, for the runs of a set its rate bound passes (step_control)
_bound_plain, _bound_t1, _bound_t2 = make_steps(LANES, estimate=False)
# a narrowed set's loops (lanes.STEP_WIDTHS below LANES; modes 0 and 2, with the estimate)
_plain_16, _, _t2_16 = make_steps(16)
_plain_4, _, _t2_4 = make_steps(4)
assert STEP_WIDTHS == (LANES, 16, 4), "run_period's loops are those of lanes.STEP_WIDTHS"


@njit(cache=True, fastmath=FASTMATH)
def run_period(lane_set, live, mode, width, N, ctab, per_step, accuracy, K, max_refine, radius, fine_tab, fine_ready,
               saved, co, out_refine, out_limited, flagged, ptab, dense_stride, dense_idx, dense_row, out_dense):
    """One forcing period of a lane set (``lane_set``, (N_LANE_ROWS, LANES)), in runs of steps,
    each followed by the accuracy control (:func:`end_piece`; ``live[l]`` the output row of
    lane l's trajectory, -1 none). ``mode`` 0: state only, 1: one tangent vector, 2: two and
    the divergence; ``width``: the lanes stepped, LANES or (modes 0 and 2, a set whose active
    lanes are its first) a smaller one of :data:`.lanes.STEP_WIDTHS`.
    Afterwards row R_TIN holds the time into the period of each lane's escape (NaN: none).

    Dense output (``dense_stride`` > 0): after every ``dense_stride`` steps, x and v of the
    set's lanes ``l < len(dense_idx)`` go to ``out_dense[dense_idx[l], dense_row + k]`` (NaN for
    a lane that escaped), k counting the points of this period.

    DESIGN CHOICE: one compiled function for every runner's periods (the fixed-window runner
    and both sets of the adaptive one), not an inline function: the step loops are then
    compiled once, not copied into each call site of each runner by numba's IR inlining, which
    was most of the runners' compile time (issue 20: a fresh checkout compiled for minutes). The
    set is copied into a local buffer first (2432 numbers, <1 % of a period's work), because a
    local allocation with constant shape is what lets LLVM prove the lane rows apart and
    vectorise the step loops without runtime overlap checks; the buffer has the step loops' own
    rows too (the RK4 stages' copies of the coefficients, :data:`.lanes.R_STAGES`, and the
    Jacobian's, :data:`.lanes.R_JAC`), filled after the copy and never copied back."""
    # DESIGN CHOICE: a narrowed set copies, starts and checks its first ``width`` lanes only (the
    # others are parked, with no trajectory): run for run, the 64-lane passes cost a lone
    # trajectory's long tail (unsettled, or confirming chaos, up to 5000 periods) more than its
    # steps. Row R_RUNS is copied whole (it is per run of the period, not per lane), and the
    # parked lanes' R_TIN is NaN (no escape), as the runners read it for every lane.
    lane = np.empty((N_STEP_ROWS, LANES))
    for r in range(N_LANE_ROWS):
        for l in range(width):
            lane[r, l] = lane_set[r, l]
    fill_step_rows_of(lane, width)
    for l in range(width, LANES):
        lane[R_RUNS, l] = lane_set[R_RUNS, l]
    for l in range(LANES):
        lane[R_TIN, l] = np.nan
    rate = bound_rate(accuracy)
    count = dense_idx.shape[0]
    j = np.int64(0)  # not a literal 0: see step_control.recompute_run
    while j < N:
        # DESIGN CHOICE: a narrowed set (few lanes, the adaptive runner's tail) always takes the
        # loops with the estimate: more inlined loops would cost compile time for a set that
        # is a small part of the work. Its runs are long all the same where the period before
        # allows (a long run, :func:`.step_control.run_end`): its steps are bound by the latency
        # of one lane's RK4 chain, so the estimate costs them nothing, but each run's flag pass
        # and start state cost a lone lane a fifth of its period in runs of 16 steps (issue 20).
        if width < LANES:
            estimated = True
            long_run = per_step and not needs_estimate(lane, j)
        else:
            estimated = (not per_step) or needs_estimate(lane, j)
            long_run = per_step and not estimated
        end = run_end(lane, j, N, dense_stride, per_step, long_run)
        start_piece(lane, mode != 0, width)
        n = end - j
        off = 2 * j
        if not estimated:
            if mode == 0:
                _bound_plain(n, ctab, off, lane, K)
            elif mode == 1:
                _bound_t1(n, ctab, off, lane, K)
            else:
                _bound_t2(n, ctab, off, lane, K)
        elif mode == 0:
            if width == LANES:
                _steps_plain(n, ctab, off, lane, K)
            elif width == 16:
                _plain_16(n, ctab, off, lane, K)
            else:
                _plain_4(n, ctab, off, lane, K)
        elif mode == 1:
            _steps_t1(n, ctab, off, lane, K)
        elif width == LANES:
            _steps_t2(n, ctab, off, lane, K)
        elif width == 16:
            _t2_16(n, ctab, off, lane, K)
        else:
            _t2_4(n, ctab, off, lane, K)
        if end_piece(lane, live, ctab[2 * end], per_step, accuracy, K, rate, radius, width) > 0:
            recompute_run(lane, live, N, j, end, mode, per_step, estimated, long_run, accuracy, K, rate, max_refine,
                          radius, fine_tab, fine_ready, saved, co, out_refine, out_limited, flagged, ptab, width)
        if per_step:
            note_run(lane, live, j, end, width)
        if dense_stride > 0 and end % dense_stride == 0:
            row = dense_row + end // dense_stride - 1
            for l in range(count):
                out_dense[dense_idx[l], row, 0] = lane[R_X, l] if live[l] >= 0 else np.nan
                out_dense[dense_idx[l], row, 1] = lane[R_V, l] if live[l] >= 0 else np.nan
        j = end
    for r in range(N_LANE_ROWS):
        for l in range(width):
            lane_set[r, l] = lane[r, l]
    for l in range(width, LANES):
        lane_set[R_RUNS, l] = lane[R_RUNS, l]
        lane_set[R_TIN, l] = np.nan

