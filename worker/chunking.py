"""Chunk sizes: how many grid points a task holds, and how a grid's dimensions are cut into chunks."""

from __future__ import annotations

import math

__all__ = ["choose_chunks", "square_chunks", "default_chunk_points", "chunk_grid", "chunk_slices", "DEFAULT_CHUNK_SHARE",
           "DEFAULT_CHUNK_MIN", "DEFAULT_CHUNK_MAX"]

#: A job's default chunk size (``options.chunk_points`` not given): 1/DEFAULT_CHUNK_SHARE of its
#: grid points, within [DEFAULT_CHUNK_MIN, DEFAULT_CHUNK_MAX] (:func:`default_chunk_points`).
DEFAULT_CHUNK_SHARE = 8
DEFAULT_CHUNK_MIN = 256
DEFAULT_CHUNK_MAX = 1024


def chunk_grid(shape: tuple[int, ...], chunks: tuple[int, ...]) -> tuple[int, ...]:
    """Number of chunks along each dimension of a grid of lengths ``shape`` cut in ``chunks``."""
    return tuple(-(-n // c) for n, c in zip(shape, chunks))


def chunk_slices(shape: tuple[int, ...], chunks: tuple[int, ...], index: int) -> tuple[slice, ...]:
    """The slices, one per dimension, of chunk ``index`` (C order over :func:`chunk_grid`): the
    numbering of a job's chunk tasks (:meth:`worker.planning.Plan.block`)."""
    out = []
    for n, c, g in zip(reversed(shape), reversed(chunks), reversed(chunk_grid(shape, chunks))):
        index, j = divmod(index, g)
        out.append(slice(j * c, min(n, (j + 1) * c)))
    return tuple(reversed(out))


def default_chunk_points(points: int) -> int:
    """The chunk size of a job of ``points`` grid points that did not choose one.

    DESIGN CHOICE: every task costs about the same beyond its kernels, however many points it
    holds: dask's messages for it (submission, completion, its record fetched and released) and
    the zarr write of one chunk of every variable, ~20-30 ms of CPU in all on this project's
    2-core machine, against ~0.35 s of kernels for 256 points at the default 600 periods. At a
    fixed 256 points that was 6-8 % of benchmarks/scaling.py's map on two workers. Chunks of an
    eighth of the grid (768 points there: 13 tasks, not 35) ran it in 0.85-0.97 of the time on
    two workers (medians of 4-8 rounds in four runs, alternating the sizes on one server) and
    0.97 on one. An eighth, so that a job still has 8 chunks (and its check tasks) to share
    between workers. The price: the last task may leave a worker idle for up to one task's
    length (once 1.0 s of a 6.9 s run on two workers; most runs 0.0-0.2 s). At most 1024
    points, so no task of a large map runs much over a second (a dismissal waits for a block,
    other jobs' tasks for a free worker); at least 256, below which the per-task cost
    dominates. It depends on the request alone (not on the cluster), so a job is planned the
    same on every restart.
    """
    share = -(-int(points) // DEFAULT_CHUNK_SHARE)
    return max(DEFAULT_CHUNK_MIN, min(DEFAULT_CHUNK_MAX, share))


def choose_chunks(
    shape: tuple[int, ...], points: int, unsplit: tuple[bool, ...] | None = None, align: int = 1,
    last: int | None = None,
) -> tuple[int, ...]:
    """Chunk lengths with about ``points`` grid points per chunk (at least one point each).

    Dimensions are filled from the last: the last dimension takes up to ``points`` values (cut
    into equal pieces), the one before it takes what the budget still allows, and so on.
    Dimensions marked in ``unsplit`` are always whole (they count against the budget first).
    With ``align`` > 1 (the kernels' lockstep width), a dimension that must be cut is cut into
    multiples of ``align`` where the budget allows, so no kernel call pads lanes but the last.

    ``last``: a dimension filled after all the others (the one whose values change the kernels'
    steps per period, Omega). The others are then cut in multiples of ``align`` wherever they are
    longer than it, so the points of a chunk that share a step count are whole lockstep blocks.
    DESIGN CHOICE: cut the other way, an F x Omega chunk held 5 F values x 48 Omega values, whose
    four step counts made groups of 65-100 points, each padded to two 64-lane blocks: the
    chunk tasks ran 1.9x the lanes the kernels need on the whole grid (benchmarks/scaling.py).
    """
    unsplit = unsplit or (False,) * len(shape)
    chunks = [n if keep else 0 for n, keep in zip(shape, unsplit)]
    budget = max(1, points // max(1, math.prod(n for n, keep in zip(shape, unsplit) if keep)))
    order = [i for i in reversed(range(len(shape))) if i != last]
    if last is not None:
        order.append(last)
    for i in order:
        if unsplit[i]:
            continue
        pieces = max(1, -(-shape[i] // max(1, budget)))  # how many chunks this dimension needs
        if last is not None and i != last and not unsplit[last] and align > 1 and shape[i] > align:
            c = _blocks_per_step_count(shape[i], budget, align, pieces)
        elif pieces > 1 and align > 1 and budget >= align:
            c = (budget // align) * align  # whole lockstep blocks
        else:
            c = max(1, -(-shape[i] // pieces))  # … of equal length, so the last one is not a sliver
        chunks[i] = c
        budget = max(1, budget // c)
    return tuple(max(1, c) for c in chunks)


def _blocks_per_step_count(n: int, budget: int, align: int, pieces: int) -> int:
    """The chunk length of a dimension of ``n`` values cut before ``last`` (choose_chunks):
    whole lockstep blocks of ``align`` points per step count, in as few pieces as the budget allows.

    DESIGN CHOICE: the dimension whole where the budget holds it: cut at the largest multiple
    of ``align`` within the budget, as before, a 1000 x 1000 F x Omega map made 960-point chunks
    and 40-point ones, 2000 tasks for the lanes of 1000 (the 40 points of a step count pad one
    block either way), and every task costs ~75-100 ms beyond its kernels on the shared 2-core
    machine (benchmarks/orchestration.py). Whole, a chunk that holds several step counts pads at most
    one block more per step count where one straddled the kernels' sub-blocks (then 4 blocks
    cut across step counts; now cut per step count, worker.kind_support.simulation.sub_blocks):
    as little as the sliver chunk's padding where a step count has 16 blocks or more, or where
    the chunk holds one step count (the budget takes the dimension once but not twice); below
    that the cut stays, 100 values as 64 + 36 (one block each). A dimension longer than the
    budget is cut in pieces of equal length rounded up to whole blocks (10000 values in a
    budget of 1024: 10 pieces, not 11 of 960)."""
    if n <= budget and (budget < 2 * n or n >= 16 * align):
        return n
    most = max(align, (min(n, budget) // align) * align)
    if pieces > 1:
        return min(most, -(-(-(-n // pieces)) // align) * align)
    return most


def square_chunks(shape: tuple[int, int], points: int, narrow: tuple[int, int] | None = None) -> tuple[int, int]:
    """Chunk lengths of a 2-D grid with about ``points`` points per chunk, as square as the
    grid allows (a dimension shorter than the side is whole), each dimension in equal pieces;
    with ``narrow = (axis, length)`` that axis is cut in pieces of at most ``length`` and the
    other takes the rest of the budget.

    DESIGN CHOICE: for refined maps (:mod:`worker.refinement`), whose level tasks read their
    chunk with a halo of up to two coarse cells: a task reads every zarr chunk its window
    touches, and thin chunks multiply them. With 3 x 257 chunks (what :func:`choose_chunks`
    cuts a 257 x 257 map into) a level task read ~45 chunks of every variable and the 257 x 257
    map of tests/test_refinement.py took 57 s in 516 tasks; square chunks of the same size touch
    at most 9 (4 where the halo is shorter than a chunk). ``narrow`` is for a frequency axis:
    the kernels run in lockstep only points of one step count (a function of Omega), and a level
    task computes few points, so each step count its chunk spans is a lockstep block mostly
    padding. The coarse lattice of a 256 x 256 Fig. 7 map cost 12.3 s computed in its 16 square
    64 x 64 chunks (44 step-count groups) against 4.2 s in one call (9 groups)."""
    if narrow is not None:
        axis, length = narrow
        cut = [0, 0]
        cut[axis] = max(1, min(shape[axis], length))
        cut[1 - axis] = max(1, min(shape[1 - axis], points // cut[axis]))
        first, second = cut
    else:
        first = max(1, min(shape[0], math.isqrt(max(1, points))))
        second = max(1, min(shape[1], points // first))
        first = max(1, min(shape[0], points // second))
    out = []
    for n, c in zip(shape, (first, second)):
        pieces = -(-n // c)
        out.append(-(-n // pieces))
    return out[0], out[1]
