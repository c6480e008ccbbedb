"""Period-doubling cascades: a branch followed to its period doubling, then the period-2p branch born there, and so on."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .bifurcations import switch_period_doubling
from .branch import continue_orbit
from .options import ContinuationOptions
from .results import Branch, SpecialPoint
from .seeds import Seed

__all__ = ["Cascade", "follow_period_doublings"]


@dataclass(frozen=True)
class Cascade:
    """A followed period-doubling cascade: ``branches`` (periods p, 2p, 4p, ...; each up to
    its period doubling), ``points`` (the period doublings, :class:`SpecialPoint`, in order),
    ``stop_reason``: ``"done"`` (as many doublings as asked), ``"no_doubling"`` (the last
    branch ended without one: its own ``stop_reason`` says why) or ``"switch_failed"``."""

    branches: tuple[Branch, ...]
    points: tuple[SpecialPoint, ...]
    stop_reason: str

    @property
    def values(self) -> np.ndarray:
        """The parameter at each period doubling, shape (len(points),)."""
        return np.array([p.value for p in self.points])

    def ratios(self) -> np.ndarray:
        """(l_k - l_{k-1})/(l_{k+1} - l_k) of successive doubling values (Feigenbaum's delta
        is their limit, 4.669...), shape (max(len(points) - 2, 0),)."""
        d = np.diff(self.values)
        return d[:-1] / d[1:]


def follow_period_doublings(seed: Seed, parameter: str, bounds: Sequence[float], doublings: int, *,
                            direction: int = 1, options=None) -> "Cascade":
    """Follow a period-doubling cascade: the seed's branch up to its first period doubling,
    then the period-2p branch born there up to its own, ``doublings`` times.

    Returns a :class:`Cascade`; it stops early, with fewer points, if a branch ends without
    a period doubling or switching fails. One step size (the first branch's steps per
    period) serves the whole cascade.
    """
    if isinstance(doublings, bool) or not isinstance(doublings, (int, np.integer)) or doublings < 1:
        raise ValueError(f"'doublings': must be an integer >= 1, got {doublings!r}")
    options = ContinuationOptions.coerce(options)
    branches, points = [], []
    current = seed
    step_options = options
    for _ in range(int(doublings)):
        br = continue_orbit(current, parameter, bounds, direction=direction, options=step_options,
                            stop_at=("period_doubling",))
        branches.append(br)
        pds = [b for b in br.bifurcations if b.kind == "period_doubling"]
        if not pds:
            return Cascade(tuple(branches), tuple(points), "no_doubling")
        points.append(pds[0])
        step_options = options.replace(steps_per_period=br.steps_per_period)
        if len(points) == doublings:
            break
        try:
            current = switch_period_doubling(pds[0], options)
        except ValueError:
            return Cascade(tuple(branches), tuple(points), "switch_failed")
    return Cascade(tuple(branches), tuple(points), "done")
