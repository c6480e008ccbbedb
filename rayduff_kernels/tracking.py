"""Attractors followed along a parameter: each value's attractors matched to the previous value's by the distance between their strobe sets.

Pure numpy. An attractor at one parameter value is given by its *strobe set*: points (x, v)
of the period map on it (a periodic attractor's p cycle points, an aperiodic one's last strobe
points of one trajectory: the ``representative`` of
:func:`rayduff_kernels.attractors.catalogue_table`). Consecutive values' attractors are matched
one to one by the Hausdorff distance between their strobe sets (:func:`strobe_set_distance`),
nearest pairs first, and only within ``max_distance``; an attractor matched keeps its id; one
not matched is matched, the same way, to the attractors seen earlier and missing at the value
before (found again, it keeps its old id); one matched to neither is *born* (a new id); one of
the previous value left unmatched *dies* there (its id comes back only if it is found again). This is the matching of Attractors.jl's global continuation
(``MatchBySSSetDistance``, Datseris, Luiz, Pereira & Feudel, SIAM Review 2024), with a
deterministic greedy assignment.

DESIGN CHOICE: greedy nearest-pair assignment rather than an optimal one (Hungarian,
``scipy.optimize.linear_sum_assignment``): an optimal assignment minimises the sum of the
distances, so it may pair an attractor with a farther one to let two others pair, which is not
"the same attractor moved a little"; nearest pairs first never does that, and ties are broken
by the attractors' canonical order, so the ids depend on the catalogues alone.

DESIGN CHOICE: the Hausdorff distance (the largest distance from a point of either set to the
other set) rather than the distance between centroids: a period-doubled orbit, born from a
period-1 orbit, starts with its two points on either side of the old one and is matched to it
(the attractor continues, with another period); two attractors with the same centroid (an
orbit and a chaotic band around it) are not confused.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

__all__ = ["strobe_set_distance", "match_attractors", "follow_attractors"]


def _finite_rows(points) -> np.ndarray:
    a = np.asarray(points, dtype=float).reshape(-1, 2)
    return a[np.isfinite(a).all(axis=1)]


def strobe_set_distance(a, b) -> float:
    """The Hausdorff distance between two strobe sets ``a`` (m, 2) and ``b`` (n, 2) of points
    (x, v), Euclidean in the (x, v) plane (x and v units alike); rows with a NaN are left out.
    Infinite when either set has no finite point."""
    a, b = _finite_rows(a), _finite_rows(b)
    if a.shape[0] == 0 or b.shape[0] == 0:
        return float("inf")
    d = np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=-1))
    return float(max(d.min(axis=1).max(), d.min(axis=0).max()))


def match_attractors(previous: Sequence, current: Sequence, max_distance: float) -> tuple[np.ndarray, np.ndarray]:
    """Match the attractors of one parameter value (``current``: their strobe sets, each (k, 2),
    in canonical order) to those of the value before (``previous``).

    Pairs closer than or at ``max_distance`` are taken nearest first (ties: previous index, then
    current index); each attractor is in at most one pair. Returns ``(match, distance)``, both of
    length ``len(current)``: the index in ``previous`` each current attractor is matched to (-1:
    none, it is born here) and the distance of its pair (NaN where none)."""
    if not (np.isfinite(max_distance) and max_distance >= 0):
        raise ValueError(f"max_distance: must be a finite number >= 0, got {max_distance!r}")
    n_prev, n_cur = len(previous), len(current)
    match = np.full(n_cur, -1, dtype=np.int64)
    dist = np.full(n_cur, np.nan)
    if n_prev == 0 or n_cur == 0:
        return match, dist
    d = np.array([[strobe_set_distance(p, c) for c in current] for p in previous])
    i, j = np.nonzero(d <= max_distance)
    order = np.lexsort((j, i, d[i, j]))
    taken_prev = np.zeros(n_prev, dtype=bool)
    for k in order:
        a, b = i[k], j[k]
        if taken_prev[a] or match[b] >= 0:
            continue
        taken_prev[a] = True
        match[b] = a
        dist[b] = d[a, b]
    return match, dist


def follow_attractors(catalogues: Sequence[Sequence],
                      max_distance: float) -> tuple[list[np.ndarray], list[np.ndarray], int]:
    """Ids of attractors followed along a parameter, kept through gaps.

    ``catalogues``: one entry per parameter value, in the order the parameter is followed, each
    the strobe sets of that value's attractors (canonical order). Each value's attractors are
    matched first to the value before's (:func:`match_attractors`); those left over then to every
    attractor seen earlier and not present at the value before, by its last strobe set, the same
    way (nearest pairs first, within ``max_distance``): an attractor that the initial conditions
    missed at some values (its basin there smaller than their spacing) keeps its id when it is
    found again. Only one matched to neither is born and takes the next id. Ids count from 0 in
    order of birth (first value first, then the canonical order at the value of birth), so they
    depend on the catalogues alone.

    DESIGN CHOICE: continuation before revival: an attractor present at the value before is the
    first candidate (it moved a little), and only the rest may be an earlier one found again
    (Attractors.jl's global continuation matches against every attractor seen so far, its
    ``use_vanished`` option). Matching against all at once could hand a continuing attractor's
    id to a nearer vanished one.

    Returns ``(ids, distances, n)``: per value an int64 array of its attractors' ids, per value
    the distance of each one's match (to the value before's set, or for one found again to its
    last set; NaN where born), and the number of ids given."""
    ids: list[np.ndarray] = []
    distances: list[np.ndarray] = []
    previous: Sequence = ()
    prev_ids = np.zeros(0, dtype=np.int64)
    last_seen: dict[int, np.ndarray] = {}  # every id's last strobe set
    n = 0
    for sets in catalogues:
        match, dist = match_attractors(previous, sets, max_distance)
        here = np.full(len(sets), -1, dtype=np.int64)
        here[match >= 0] = prev_ids[match[match >= 0]]
        rest = np.flatnonzero(match < 0)
        present = set(prev_ids.tolist())
        gone = [a for a in sorted(last_seen) if a not in present]
        if rest.size and gone:
            again, d2 = match_attractors([last_seen[a] for a in gone], [sets[j] for j in rest], max_distance)
            for j, m, d in zip(rest, again, d2):
                if m >= 0:
                    here[j] = gone[m]
                    dist[j] = d
        for j in range(len(sets)):
            if here[j] < 0:
                here[j] = n
                n += 1
            last_seen[int(here[j])] = np.asarray(sets[j])
        ids.append(here)
        distances.append(dist)
        previous, prev_ids = sets, here
    return ids, distances, n
