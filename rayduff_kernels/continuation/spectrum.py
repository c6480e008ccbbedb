"""Floquet multipliers of a 2x2 monodromy matrix and the test functions built from them.

For the p-th iterate's monodromy matrix M (2, 2), with tr = trace and det = determinant:

- det(M - I) = (1 - mu1)(1 - mu2): changes sign when a real multiplier crosses +1 (fold or
  branch point); positive for a complex pair;
- det(M + I) = (1 + mu1)(1 + mu2): changes sign when a real multiplier crosses -1 (period
  doubling);
- det(M) - 1 = |mu|^2 - 1 for a complex pair (tr^2 < 4 det): changes sign when the pair
  crosses the unit circle (Neimark-Sacker); with real multipliers it is a neutral saddle,
  no bifurcation.
"""

from __future__ import annotations

import numpy as np

__all__ = ["multipliers", "test_values", "TEST_NAMES"]

#: test functions in the order of :func:`test_values`
TEST_NAMES = ("det(M - I)", "det(M + I)", "det(M) - 1", "tr(M)^2 - 4 det(M)")


def multipliers(M: np.ndarray) -> np.ndarray:
    """The two eigenvalues of M (complex128, shape (2,)), largest modulus first (a complex
    pair: positive imaginary part first)."""
    tr = M[0, 0] + M[1, 1]
    det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
    disc = 0.25 * tr * tr - det
    if disc >= 0.0:
        r = np.sqrt(disc)
        # DESIGN CHOICE: the root of larger modulus first, the other from det/mu1 (no cancellation)
        mu1 = 0.5 * tr + (r if tr >= 0 else -r)
        mu2 = det / mu1 if mu1 != 0.0 else 0.5 * tr - (r if tr >= 0 else -r)
        out = np.array([mu1, mu2], dtype=np.complex128)
        return out if abs(mu1) >= abs(mu2) else out[::-1]
    im = np.sqrt(-disc)
    return np.array([complex(0.5 * tr, im), complex(0.5 * tr, -im)])


def test_values(M: np.ndarray) -> np.ndarray:
    """(det(M - I), det(M + I), det(M) - 1, tr^2 - 4 det): see the module notes."""
    tr = M[0, 0] + M[1, 1]
    det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
    return np.array([1.0 - tr + det, 1.0 + tr + det, det - 1.0, tr * tr - 4.0 * det])
