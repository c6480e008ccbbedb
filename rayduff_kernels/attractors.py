"""Attractors of a job: per-block catalogues from trajectories, and the merge that gives global ids.

Pure numpy (and scipy's connected components). Every settled bounded trajectory (regime
periodic, quasi-periodic, chaotic or weakly chaotic) is on an attractor; escaped points get id
:data:`ESCAPED_ID` (-1) and unsettled ones :data:`UNSETTLED_ID` (-2).

Identification (the recurrence idea of Attractors.jl, Datseris & Wagemakers, Chaos 32, 023104,
2022, adapted to independent trajectories: ../shared/notes/attractors.md):

* a trajectory occupies cells of a grid over the (x, v) plane of the period map:
  - a periodic orbit of period p, the cells of its p cycle points (simulate's ``cycle``) on a
    grid of side ``cycle_tol`` [1e-3] (its *class* is p);
  - an aperiodic orbit (quasi-periodic or chaotic), the cells of its last
    ``attractor_points`` [64] strobe points on a grid of side ``cell_size`` [0.05] (class 0);
* two trajectories of one class are on the same attractor when a cell of one is the same
  as, or one of the 8 neighbours of, a cell of the other; attractors are the connected
  components of that relation (a cycle sampled at another phase occupies the same cells,
  so matching is phase-independent; two cycle points closer than ``cycle_tol`` always touch).

Why the result does not depend on the chunking: the relation "some cell of A touches some cell
of B" holds for a union A = A1 + A2 exactly when it holds for A1 or for A2. So a block may
merge its trajectories into components first and keep only each component's cell set: the
job-level merge (:func:`merge`) of those sets gives the connected components of all the
job's trajectories, whatever the blocks, their order or the number of workers. Global ids are
ordered by a canonical key, (class: periods ascending, aperiodic last; then the smallest
occupied cell), never by discovery order. The catalogue's sums are exact (integers), so its
numbers are bit-identical too.

DESIGN CHOICE: components of cell sets instead of clustering (DBSCAN, whose labels change from
run to run, pynamicalsys) or a shared mutable cell map (Attractors.jl's finite-state machine,
which needs the trajectories in sequence): every block works alone and the merge is a union.
Limitation: two distinct attractors of one class closer than one cell are reported as one.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from .basin_metrics import binomial_share
from .classify import canonical_cycle
from .options import ScanOptions
from .scan import as_options
from .types import APERIODIC_REGIMES, Regime

__all__ = ["ESCAPED_ID", "UNSETTLED_ID", "identify", "merge", "relabel", "catalogue_table", "CATALOGUE_KEYS",
           "periodic_cycles"]

#: Attractor id of an escaped trajectory.
ESCAPED_ID = -1
#: Attractor id of an unsettled trajectory.
UNSETTLED_ID = -2

_OFF = np.int64(1 << 30)
_LIM = float((1 << 30) - 4)
#: Exponent sums are kept as integers in units of 2^-_QBITS (1/time), split in two words.
_QBITS = 32
_SPLIT = 28
_QMAX = float(1 << 23)

#: The arrays of a catalogue (attractor axis first): what :func:`identify` returns and :func:`merge` takes.
CATALOGUE_KEYS = ("period", "key", "count", "regime_counts", "lle_sum", "lle2_sum", "lle_count", "lle2_count",
                  "representative", "rep_key", "cell_key", "cell_attractor", "n_points", "n_escaped", "n_unsettled")

_N_REGIMES = len(Regime)


def _cells(points: np.ndarray, h: float) -> np.ndarray:
    """Packed cell keys (int64) of points (m, 2) on a grid of side h (coordinates clipped far out)."""
    ij = np.clip(np.floor(points / h), -_LIM, _LIM).astype(np.int64)
    return ((ij[:, 0] + _OFF) << np.int64(32)) | (ij[:, 1] + _OFF)


_NEIGHBOURS = tuple(np.int64(dx) * np.int64(1 << 32) + np.int64(dv) for dx, dv in ((1, -1), (1, 0), (1, 1), (0, 1)))


def _components(member: np.ndarray, cls: np.ndarray, cell: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Connected components of members through their cells.

    ``member`` (m,) member index of each (class, cell) entry, ``cls`` (m,) its class, ``cell``
    (m,) its packed cell. Returns (component of each member (n_members,), and for the
    components' union cell sets: class, cell, component of each unique (class, cell))."""
    n_members = int(member.max()) + 1 if member.size else 0
    if member.size == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    # nodes: unique (class, cell) pairs
    pair = np.stack([cls, cell], axis=1)
    uniq, inv = np.unique(pair, axis=0, return_inverse=True)
    inv = inv.ravel()
    n_nodes = uniq.shape[0]
    u_cls, u_cell = uniq[:, 0], uniq[:, 1]
    rows, cols = [], []
    # a member's cells are one component: link each to the member's first cell
    order = np.argsort(member, kind="stable")
    m_sorted = member[order]
    first = np.r_[0, np.flatnonzero(np.diff(m_sorted)) + 1]
    first_node = np.repeat(inv[order][first], np.diff(np.r_[first, m_sorted.size]))
    rows.append(inv[order])
    cols.append(first_node)
    # touching cells of one class: same class and a neighbour's key (uniq is sorted by (class, cell))
    for d in _NEIGHBOURS:
        want = np.stack([u_cls, u_cell + d], axis=1)
        pos = _find_rows(uniq, want)
        hit = pos >= 0
        rows.append(np.flatnonzero(hit))
        cols.append(pos[hit])
    r = np.concatenate(rows)
    c = np.concatenate(cols)
    graph = coo_matrix((np.ones(r.size, dtype=np.int8), (r, c)), shape=(n_nodes, n_nodes))
    _, node_comp = connected_components(graph, directed=False)
    member_comp = np.full(n_members, -1, dtype=np.int64)
    member_comp[member] = node_comp[inv]
    return member_comp, u_cls, u_cell, node_comp.astype(np.int64)


def _find_rows(sorted_rows: np.ndarray, want: np.ndarray) -> np.ndarray:
    """Index of each row of ``want`` in the lexicographically sorted unique rows (n, 2), or -1."""
    if sorted_rows.shape[0] == 0:
        return np.full(want.shape[0], -1, dtype=np.int64)
    # classes are small non-negative ints and cells < 2^63: compare as structured pairs
    a = np.ascontiguousarray(sorted_rows).view([("c", np.int64), ("k", np.int64)]).ravel()
    b = np.ascontiguousarray(want).view([("c", np.int64), ("k", np.int64)]).ravel()
    pos = np.searchsorted(a, b)
    pos_c = np.minimum(pos, a.size - 1)
    found = (a[pos_c]["c"] == b["c"]) & (a[pos_c]["k"] == b["k"])
    return np.where(found, pos_c, -1)


def _quantise(values: np.ndarray) -> np.ndarray:
    """Exact integer sums of exponents: (hi, lo) words of round(value * 2^32), per value."""
    q = np.round(np.clip(values, -_QMAX, _QMAX) * float(1 << _QBITS)).astype(np.int64)
    return np.stack([q >> np.int64(_SPLIT), q & np.int64((1 << _SPLIT) - 1)], axis=-1)


def _dequantise(words: np.ndarray, count: np.ndarray) -> np.ndarray:
    out = np.full(words.shape[0], np.nan)
    for a in range(words.shape[0]):
        if count[a] > 0:
            total = (int(words[a, 0]) << _SPLIT) + int(words[a, 1])
            out[a] = total / float(1 << _QBITS) / int(count[a])
    return out


def _flat(result: Mapping[str, np.ndarray], key: str, trailing: int) -> np.ndarray:
    a = np.asarray(result[key])
    return a.reshape((-1,) + a.shape[a.ndim - trailing:]) if trailing else a.reshape(-1)


def _periodic(regime: np.ndarray, period: np.ndarray, K: int) -> np.ndarray:
    """Which trajectories are periodic with a period their K strobe points hold."""
    return (regime == int(Regime.PERIODIC)) & (period > 0) & (period <= K)


def periodic_cycles(regime: np.ndarray, period: np.ndarray, tail: np.ndarray,
                    cycle: np.ndarray | None = None) -> np.ndarray:
    """Each periodic trajectory's cycle points as :func:`identify` reads them, phase-canonical
    (:func:`rayduff_kernels.classify.canonical_cycle`: the lexicographically smallest point
    first). ``regime``, ``period`` (n,); ``tail``, ``cycle`` (n, K, 2) (simulate's outputs,
    flat): a periodic orbit's points are its ``cycle`` output (Newton-corrected) where given,
    else its tail's last p. Returns (n, K, 2), NaN beyond p and for rows not periodic."""
    regime = np.asarray(regime).astype(np.int64)
    period = np.asarray(period).astype(np.int64)
    src = np.array(tail, dtype=np.float64)
    K = src.shape[1]
    periodic = _periodic(regime, period, K)
    if cycle is not None:
        cyc = np.asarray(cycle, dtype=np.float64)
        for p in np.unique(period[periodic]):
            rows = np.flatnonzero(periodic & (period == p))
            src[rows] = np.nan
            src[rows, K - p:] = cyc[rows, :p]
    return canonical_cycle(src, np.where(periodic, period, 0))


def identify(results: Sequence[Mapping[str, np.ndarray]] | Mapping[str, np.ndarray],
             options: ScanOptions | Mapping | None = None, *,
             counted: Sequence[bool] | None = None) -> tuple[list[np.ndarray], dict[str, np.ndarray]]:
    """The attractors of one block of trajectories, with each trajectory's local attractor id.

    ``results``: one or several outputs of :func:`rayduff_kernels.simulate` (each needs
    ``regime``, ``period``, ``tail``, ``lle``, ``lle2``; ``cycle`` is used where all have it),
    e.g. a block's points and their
    sensitivity twins, identified together; ``counted``: which of them count in the basin
    fractions and exponent means (default: only the first). Returns ``(ids, catalogue)``:
    ``ids``, one int64 array per result, its shape, holding the local attractor index (0 ..
    A-1), :data:`ESCAPED_ID` or :data:`UNSETTLED_ID`; ``catalogue``, a dict of numpy arrays
    (:data:`CATALOGUE_KEYS`) that :func:`merge` combines with other blocks' catalogues.
    Local indices are already in canonical order within the block.
    """
    opts = as_options(options)
    if isinstance(results, Mapping):
        results = [results]
    results = list(results)
    if counted is None:
        counted = [i == 0 for i in range(len(results))]
    shapes = [np.shape(r["regime"]) for r in results]
    regime = np.concatenate([_flat(r, "regime", 0) for r in results]).astype(np.int64)
    period = np.concatenate([_flat(r, "period", 0) for r in results]).astype(np.int64)
    tail = np.concatenate([_flat(r, "tail", 2) for r in results], axis=0)
    lle = np.concatenate([_flat(r, "lle", 0) for r in results])
    lle2 = np.concatenate([_flat(r, "lle2", 0) for r in results])
    weight = np.concatenate([np.full(int(np.prod(s, dtype=np.int64)), bool(c)) for s, c in zip(shapes, counted)])
    n, K, _ = tail.shape
    periodic = _periodic(regime, period, K)
    aperiodic = np.isin(regime, APERIODIC_REGIMES)
    members = np.flatnonzero(periodic | aperiodic)
    cls = np.where(periodic, period, 0)
    cyc = np.concatenate([_flat(r, "cycle", 2) for r in results], axis=0) if all("cycle" in r for r in results) \
        else None
    cycles = periodic_cycles(regime, period, tail, cyc)
    # each member's points: the cycle (periodic) or the finite tail points (aperiodic)
    pts = np.where(periodic[:, None, None], cycles, tail)[members]
    ok = np.isfinite(pts).all(axis=-1)
    ok[~aperiodic[members]] &= np.arange(K)[None, :] < period[members][~aperiodic[members], None]
    m_idx, k_idx = np.nonzero(ok)
    h = np.where(periodic[members][m_idx], opts.cycle_tol, opts.cell_size)
    entry_cells = _cells(pts[m_idx, k_idx] / h[:, None], 1.0)
    entry_cls = cls[members][m_idx]
    present = np.zeros(members.size, dtype=bool)
    present[m_idx] = True
    member_comp, u_cls, u_cell, node_comp = _components(m_idx.astype(np.int64), entry_cls, entry_cells)
    # a member without a finite point (cannot happen for settled orbits) is left unsettled
    ids_flat = np.full(n, UNSETTLED_ID, dtype=np.int64)
    ids_flat[regime == int(Regime.ESCAPED)] = ESCAPED_ID
    n_comp = int(node_comp.max()) + 1 if node_comp.size else 0
    comp_of = np.full(members.size, -1, dtype=np.int64)
    comp_of[: member_comp.size] = member_comp
    comp_of[~present] = -1
    cat = _catalogue(n_comp, comp_of, members, cls, periodic, regime, weight, lle, lle2, pts, ok, u_cls, u_cell,
                     node_comp, K)
    order = _canonical_order(cat)
    cat, rank = _reorder(cat, order)
    good = comp_of >= 0
    ids_flat[members[good]] = rank[comp_of[good]]
    cat["n_points"] = np.array([int(weight.sum())], dtype=np.int64)
    cat["n_escaped"] = np.array([int((weight & (regime == int(Regime.ESCAPED))).sum())], dtype=np.int64)
    cat["n_unsettled"] = np.array([int((weight & (ids_flat == UNSETTLED_ID)).sum())], dtype=np.int64)
    ids, lo = [], 0
    for s in shapes:
        size = int(np.prod(s, dtype=np.int64))
        ids.append(ids_flat[lo:lo + size].reshape(s))
        lo += size
    return ids, cat


def _rep_sort_key(points: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """A member's representative key: its valid points sorted lexicographically (x, then v),
    flattened, NaN-padded: the member with the smallest key represents its attractor."""
    m, K, _ = points.shape
    p = np.where(valid[..., None], points, np.inf)
    order = np.lexsort((p[:, :, 1], p[:, :, 0]), axis=-1)
    s = np.take_along_axis(p, order[:, :, None], axis=1).reshape(m, 2 * K)
    return np.where(np.isinf(s), np.nan, s)


def _lexmin_rows(keys: np.ndarray) -> int:
    """Index of the lexicographically smallest row (NaN sorts last)."""
    k = np.where(np.isnan(keys), np.inf, keys)
    return int(np.lexsort(k.T[::-1])[0])


def _catalogue(n_comp, comp_of, members, cls, periodic, regime, weight, lle, lle2, pts, ok, u_cls, u_cell,
               node_comp, K) -> dict[str, np.ndarray]:
    period = np.zeros(n_comp, dtype=np.int64)
    key = np.zeros((n_comp, 2), dtype=np.int64)
    count = np.zeros(n_comp, dtype=np.int64)
    regime_counts = np.zeros((n_comp, _N_REGIMES), dtype=np.int64)
    lle_sum = np.zeros((n_comp, 2), dtype=np.int64)
    lle2_sum = np.zeros((n_comp, 2), dtype=np.int64)
    rep = np.full((n_comp, K, 2), np.nan)
    rep_key = np.full((n_comp, 2 * K), np.nan)
    mem_keys = _rep_sort_key(pts, ok) if members.size else np.zeros((0, 2 * K))
    m_cls = cls[members]
    m_w = weight[members]
    q1 = _quantise(np.nan_to_num(lle[members]))
    q2 = _quantise(np.nan_to_num(lle2[members]))
    for c in range(n_comp):
        sel = np.flatnonzero(comp_of == c)
        period[c] = m_cls[sel[0]]
        cells = u_cell[node_comp == c]
        key[c] = (period[c], cells.min())
        w = sel[m_w[sel]]
        count[c] = w.size
        regime_counts[c] = np.bincount(regime[members[w]], minlength=_N_REGIMES)[:_N_REGIMES]
        fin1 = w[np.isfinite(lle[members[w]])]
        lle_sum[c] = q1[fin1].sum(axis=0)
        fin2 = w[np.isfinite(lle2[members[w]])]
        lle2_sum[c] = q2[fin2].sum(axis=0)
        best = sel[_lexmin_rows(mem_keys[sel])]
        rep[c] = np.where(ok[best][:, None], pts[best], np.nan)
        rep_key[c] = mem_keys[best]
    # exponent counts: members with a finite exponent (stored beside the sums)
    return {
        "period": period, "key": key, "count": count, "regime_counts": regime_counts,
        "lle_sum": lle_sum, "lle2_sum": lle2_sum, "representative": rep, "rep_key": rep_key,
        "cell_key": np.stack([u_cls, u_cell], axis=1), "cell_attractor": node_comp,
        "lle_count": np.array([_finite_count(comp_of == c, members, lle, m_w) for c in range(n_comp)], dtype=np.int64),
        "lle2_count": np.array([_finite_count(comp_of == c, members, lle2, m_w) for c in range(n_comp)], dtype=np.int64),
    }


def _finite_count(mask, members, values, m_w) -> int:
    return int((mask & m_w & np.isfinite(values[members])).sum())


def _canonical_order(cat: Mapping[str, np.ndarray]) -> np.ndarray:
    """Attractors in canonical order: periodic by period ascending, aperiodic (class 0) last,
    then by the smallest occupied cell."""
    cls = cat["key"][:, 0]
    rank = np.where(cls == 0, np.iinfo(np.int64).max, cls)
    return np.lexsort((cat["key"][:, 1], rank))


def _reorder(cat: dict[str, np.ndarray], order: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray]:
    rank = np.empty(order.size, dtype=np.int64)
    rank[order] = np.arange(order.size)
    out = {}
    for k, a in cat.items():
        if k in ("cell_key", "cell_attractor"):
            continue
        out[k] = a[order]
    ca = rank[cat["cell_attractor"]] if cat["cell_attractor"].size else cat["cell_attractor"]
    srt = np.lexsort((cat["cell_key"][:, 1], cat["cell_key"][:, 0], ca)) if ca.size else np.zeros(0, dtype=np.int64)
    out["cell_key"] = cat["cell_key"][srt]
    out["cell_attractor"] = ca[srt]
    return out, rank


def merge(catalogues: Sequence[Mapping[str, np.ndarray]]) -> tuple[dict[str, np.ndarray], list[np.ndarray]]:
    """The job's attractors from its blocks' catalogues (any order, any chunking).

    Returns ``(catalogue, maps)``: the global catalogue (same arrays as a block's, attractors
    in canonical order, so index = global id) and, per input catalogue in the order given, an
    int64 array mapping its local index to the global id. :func:`relabel` applies a map.
    The result depends only on the union of the blocks' trajectories."""
    cats = [dict(c) for c in catalogues]
    if not cats:
        raise ValueError("merge needs at least one catalogue")
    K = cats[0]["representative"].shape[1]
    if any(c["representative"].shape[1] != K for c in cats):
        raise ValueError("catalogues come from different attractor_points / max_period options")
    sizes = [c["count"].shape[0] for c in cats]
    offsets = np.r_[0, np.cumsum(sizes)].astype(np.int64)
    member = np.concatenate([c["cell_attractor"] + offsets[b] for b, c in enumerate(cats)]).astype(np.int64)
    cells = np.concatenate([c["cell_key"].reshape(-1, 2) for c in cats], axis=0).astype(np.int64)
    total = int(offsets[-1])
    member_comp, u_cls, u_cell, node_comp = _components(member, cells[:, 0], cells[:, 1])
    n_comp = int(node_comp.max()) + 1 if node_comp.size else 0
    comp = np.full(total, -1, dtype=np.int64)
    comp[: member_comp.size] = member_comp

    def cat_all(k):
        return np.concatenate([c[k] for c in cats], axis=0)

    period = cat_all("period")
    count = cat_all("count")
    rc = cat_all("regime_counts")
    l1 = cat_all("lle_sum")
    l2 = cat_all("lle2_sum")
    n1 = cat_all("lle_count")
    n2 = cat_all("lle2_count")
    rep = cat_all("representative")
    rk = cat_all("rep_key")
    out = {
        "period": np.zeros(n_comp, dtype=np.int64), "key": np.zeros((n_comp, 2), dtype=np.int64),
        "count": np.zeros(n_comp, dtype=np.int64), "regime_counts": np.zeros((n_comp, _N_REGIMES), dtype=np.int64),
        "lle_sum": np.zeros((n_comp, 2), dtype=np.int64), "lle2_sum": np.zeros((n_comp, 2), dtype=np.int64),
        "lle_count": np.zeros(n_comp, dtype=np.int64), "lle2_count": np.zeros(n_comp, dtype=np.int64),
        "representative": np.full((n_comp, K, 2), np.nan), "rep_key": np.full((n_comp, 2 * K), np.nan),
    }
    for c in range(n_comp):
        sel = np.flatnonzero(comp == c)
        out["period"][c] = period[sel[0]]
        out["key"][c] = (period[sel[0]], u_cell[node_comp == c].min())
        out["count"][c] = count[sel].sum()
        out["regime_counts"][c] = rc[sel].sum(axis=0)
        out["lle_sum"][c] = l1[sel].sum(axis=0)
        out["lle2_sum"][c] = l2[sel].sum(axis=0)
        out["lle_count"][c] = n1[sel].sum()
        out["lle2_count"][c] = n2[sel].sum()
        best = sel[_lexmin_rows(rk[sel])]
        out["representative"][c] = rep[best]
        out["rep_key"][c] = rk[best]
    out["cell_key"] = np.stack([u_cls, u_cell], axis=1)
    out["cell_attractor"] = node_comp
    order = _canonical_order(out)
    out, rank = _reorder(out, order)
    for k in ("n_points", "n_escaped", "n_unsettled"):
        out[k] = np.array([int(sum(int(c[k][0]) for c in cats))], dtype=np.int64)
    maps = [rank[comp[offsets[b]:offsets[b + 1]]] for b in range(len(cats))]
    return out, maps


def relabel(ids: np.ndarray, mapping: np.ndarray) -> np.ndarray:
    """Global attractor ids from a block's local ``ids`` and its ``mapping`` from :func:`merge`
    (the escaped and unsettled ids are kept)."""
    ids = np.asarray(ids)
    out = ids.copy()
    hit = ids >= 0
    out[hit] = mapping[ids[hit]]
    return out


def catalogue_table(catalogue: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The catalogue as a user reads it, one entry per attractor (global id = index):

    ``kind`` (int8, :class:`Regime`: periodic, or the most common regime of an aperiodic
    attractor's trajectories; ties to the lower code), ``period`` (int16; 0 aperiodic),
    ``representative`` (A, K, 2) strobe points (a periodic attractor's cycle, phase-canonical:
    its lexicographically smallest point first; an aperiodic one's last strobe points of one
    trajectory), ``lle``, ``lle2`` (mean exponents of its trajectories, 1/time),
    ``count`` (its trajectories), ``fraction`` and ``fraction_stderr`` (basin fraction among all
    points, binomial standard error sqrt(f (1 - f) / n)), and ``n_points``."""
    n = int(catalogue["n_points"][0])
    count = catalogue["count"]
    period = catalogue["period"]
    rc = catalogue["regime_counts"]
    kind = np.where(period > 0, int(Regime.PERIODIC), np.argmax(rc, axis=1)).astype(np.int8)
    f, se = binomial_share(count, n)
    return {
        "kind": kind, "period": period.astype(np.int16), "representative": catalogue["representative"],
        "lle": _dequantise(catalogue["lle_sum"], catalogue["lle_count"]),
        "lle2": _dequantise(catalogue["lle2_sum"], catalogue["lle2_count"]),
        "count": count, "fraction": f, "fraction_stderr": se, "n_points": n,
    }

