"""The lane set: the buffer in which trajectories advance in lockstep, and its row layout.

A lane set is one float64 array of shape (:data:`N_LANE_ROWS`, :data:`LANES`): column l is one
trajectory's lane, each row one per-lane quantity (state, tangent vectors, the model's
coefficients, the step, the accuracy control's scratch). Both runners (:mod:`.fixed_runner`,
:mod:`.adaptive_runner`) and the period loop (:mod:`.period_runner`) speak in these rows.

DESIGN CHOICE: every per-lane array is a row of one buffer, not an array of its own. LLVM then
sees one allocation with rows at constant offsets and proves the step loops free of aliasing;
as 21 separate allocations it needed runtime overlap checks, gave up on the 2-tangent loop
(left scalar: 5-7x slower) and paid the checks on every step of the others.

Lane independence. Every lane runs the same vector code (the set's width is a compile-time
constant divisible by the vector width, so there is no scalar remainder); a short block is
padded with copies of its last trajectory. A trajectory's result therefore does not depend on
its batch or its neighbours, bit for bit.
"""

from __future__ import annotations

from numba import njit

from .rhs import jac_coefficients

__all__ = ["LANES", "N_LANE_ROWS", "R_X", "R_V", "R_U1", "R_W1", "R_U2", "R_W2", "R_DSUM", "R_MX", "R_MV", "R_EM",
           "R_EB", "R_EK1", "R_EK2", "R_G", "R_AL", "R_LAM", "R_F", "R_H", "R_HH", "R_H6", "R_T", "R_SX", "R_SV",
           "R_SU1", "R_SW1", "R_SU2", "R_SW2", "R_SDS", "R_FLAG", "R_AP", "R_EX", "R_TIN", "R_EST", "R_RUNS",
           "STEP_WIDTHS", "N_STEP_ROWS", "R_STAGES", "R_JAC", "park", "reset_tangents", "fill_step_rows",
           "fill_step_rows_of"]

#: Trajectories per lockstep lane set.
LANES = 64
#: The widths at which a set steps: all its LANES lanes, or, for a set whose few active lanes are
#: gathered first (the adaptive runner's tail, :func:`.adaptive_runner._compact`), the smallest
#: of these that holds them: each a quarter of the one before, down to 4 (one AVX2 vector).
#: Each is a compile-time constant of its step loops (:mod:`.period_runner`).
#: DESIGN CHOICE: quarters, not halves (64, 32, 16, 8, 4): each width is two more inlined step
#: loops, ~2 s of a fresh compile each, and halves gave the tail's lane work only ~10 % less.
#: With run_period compiled once, halves cost about 1 s of a fresh compile (74.9 s against 73.7 s,
#: one run each) and saved no time either:
#: benchmarks/scaling.py's map in its 8 chunks took 1.05-1.12x the whole grid's kernels with both
#: (issue 20, alternating runs, benchmarks/task_overhead.py).
STEP_WIDTHS = (LANES, 16, 4)
#: Rows of a lane set (rows 21, 22, 34, 35 are the runners' own: log sums, Gram-Schmidt scratch).
N_LANE_ROWS = 38

# Rows of a lane set (both runners share the layout of rows 0-33).
R_X, R_V, R_U1, R_W1, R_U2, R_W2, R_DSUM, R_MX, R_MV = 0, 1, 2, 3, 4, 5, 6, 7, 8
R_EM, R_EB, R_EK1, R_EK2, R_G, R_AL, R_LAM, R_F = 9, 10, 11, 12, 13, 14, 15, 16
R_H, R_HH, R_H6, R_T = 17, 18, 19, 20
R_SX, R_SV, R_SU1, R_SW1, R_SU2, R_SW2, R_SDS, R_FLAG = 23, 24, 25, 26, 27, 28, 29, 30
# the last step's a4 (first same as last), the run's largest excess (:func:`.step_loops._excess`), the
# time into the period of an escape in this period (NaN: none)
R_AP, R_EX, R_TIN = 31, 32, 33
# 1 where the lane's last run was not accepted by its rate bound alone, 0 where it was; and per
# run of the period (entry j // PIECE, the first LANES runs), 1 where the set's run there last
# period needed the error estimate (:func:`.step_control.needs_estimate`), 0 where it did not
R_EST, R_RUNS = 36, 37

#: Rows of a buffer that the step loops run in (:mod:`.period_runner`, the recomputation's narrow
#: buffer in :mod:`.step_control`): a lane set's rows, then three more copies of the model's
#: coefficients (rows R_EM .. R_F), so that each RK4 stage reads its own copy: stage s (0..3)
#: reads rows ``R_STAGES[s] .. R_STAGES[s] + 7`` (:func:`.step_loops.make_steps`); then the
#: Jacobian's coefficients (:data:`R_JAC`).
#: DESIGN CHOICE: 8 coefficients, x, v, the three step sizes and the stage phases are more
#: values than AVX2's 16 vector registers hold, so LLVM kept each coefficient in a register
#: across the step and spilled the rest to the stack (5 stores and ~17 reloads per 4 lanes of
#: a step of the plain loop). Read from a row of its own at each stage, a coefficient is a
#: memory operand of the multiply-add that uses it, loaded where it is needed, and the loop
#: body spills nothing (issue 20, micro-benchmark of the plain loop: 85 instructions per 4
#: lanes instead of 109; 241-257 -> 255-262 Msteps/s without the estimate, 179-196 -> 206-219
#: with it). The copies live only in those buffers (filled by :func:`fill_step_rows`; the
#: tangent loops read stage 1's rows at every stage), never in a runner's lane set.
R_STAGES = (R_EM, N_LANE_ROWS, N_LANE_ROWS + 8, N_LANE_ROWS + 16)
#: Rows of the Jacobian's own coefficients in those buffers: 3 eps*mu, 2 eps*beta, 2 eps*k2 and
#: 3 lambda (:func:`.rhs.jac_x`, :func:`.rhs.jac_v`), filled by :func:`fill_step_rows`.
#: DESIGN CHOICE: products of two coefficients, so computed once per lane, not at each stage of
#: each step (issue 20: with the Jacobian factored, 20 -> 13 floating-point operations per stage
#: of a tangent vector).
R_JAC = N_LANE_ROWS + 24
N_STEP_ROWS = N_LANE_ROWS + 28


@njit
def park(lane, l):
    # a parked lane rests at 0 with no forcing: it stays exactly 0, finite and cheap
    for r in range(R_EM, R_F + 1):
        lane[r, l] = 0.0
    lane[R_X, l] = 0.0
    lane[R_V, l] = 0.0
    reset_tangents(lane, l)


@njit
def reset_tangents(lane, l):
    """Lane l's tangent vectors to the identity, its divergence integral to 0."""
    lane[R_U1, l] = 1.0
    lane[R_W1, l] = 0.0
    lane[R_U2, l] = 0.0
    lane[R_W2, l] = 1.0
    lane[R_DSUM, l] = 0.0


@njit
def fill_step_rows(buf, l):
    """The step loops' own rows of lane l from its coefficients (rows R_EM .. R_F of ``buf``,
    shape (N_STEP_ROWS, width)): their copies for RK4 stages 2-4 (:data:`R_STAGES`) and the
    Jacobian's coefficients (:data:`R_JAC`)."""
    for s in range(1, 4):
        for k in range(R_F + 1 - R_EM):
            buf[R_STAGES[s] + k, l] = buf[R_EM + k, l]
    _fill_jac_rows(buf, l)


@njit(inline="always")
def fill_step_rows_of(buf, width):
    """:func:`fill_step_rows` of the first ``width`` lanes of ``buf``, the same values bit for bit.

    DESIGN CHOICE: row by row, not lane by lane: each row's copy runs along the lanes, where
    the buffer is contiguous, and vectorises; a call of :func:`fill_step_rows` per lane did 24
    strided copies each, after every copy of a set into its period's buffer (issue 20: 2 % of
    the plain benchmark's kernel time, perf)."""
    for k in range(R_F + 1 - R_EM):
        for s in range(1, 4):
            dst = R_STAGES[s] + k
            for l in range(width):
                buf[dst, l] = buf[R_EM + k, l]
    for l in range(width):
        _fill_jac_rows(buf, l)


@njit(inline="always")
def _fill_jac_rows(buf, l):
    """Lane l's Jacobian rows (:data:`R_JAC`) from its coefficients: :func:`.rhs.jac_coefficients`."""
    em3, eb2, ek2_2, lam3 = jac_coefficients(buf[R_EM, l], buf[R_EB, l], buf[R_EK2, l], buf[R_LAM, l])
    buf[R_JAC, l] = em3
    buf[R_JAC + 1, l] = eb2
    buf[R_JAC + 2, l] = ek2_2
    buf[R_JAC + 3, l] = lam3
