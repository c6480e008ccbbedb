"""The paper's printed Eq. (8)-(9), checked against a hand computation."""

from fractions import Fraction as Fr

import numpy as np
import pytest

from rayduff_kernels.paper_polynomial import paper_coefficients, paper_polynomial

# One parameter point with distinct powers of eps and Omega (lambda takes its default 1).
POINT = dict(eps=2.0, Omega=3.0, mu=1.0, beta=2.0, k1=5.0, k2=1.0, **{"lambda": 1.0}, gamma=-1.0, alpha=4.0)
F0 = Fr(1, 2)


def hand_coefficients():
    """Eq. (9) worked out by hand at POINT with F0 = 1/2, then combined as Eq. (8) prints.

    S = eps*k2*Omega^2 + 3*lambda = 2*1*9 + 3 = 21
    a = -(1/8)*S^2                                   = -441/8
    b = (1/4)*eps*beta*Omega^2*S = (1/4)*2*2*9*21     = 189
    c = -(1/4)*(3*gamma - 2*Omega^2)*S = -(1/4)(-3-18)*21 = 441/4
    d = (1/2)*eps*beta*Omega^2*(gamma + alpha) = (1/2)*36*3 = 54
    e = (1/2)*alpha^2 - gamma*(gamma - Omega^2) = 8 - (-1)(-10) = -2
    f = -(3/8)*eps*mu*Omega^2*S = -(3/8)*2*9*21       = -567/4
    g = (1/2)*[eps*mu*Omega*S - (3/2)*eps*mu*gamma*Omega^2 - eps^2*beta*k1*Omega^3]
      = (1/2)*[126 + 27 - 4*2*5*27] = (1/2)*(-927)   = -927/2
    h = -(1/2)*eps^2*alpha*k1*Omega = -(1/2)*4*4*5*3  = -120
    i = eps*mu*gamma*Omega = 2*1*(-1)*3              = -6
    j = -(1/4)*F0^2*S^2 = -(1/4)*(1/4)*441            = -441/16
    k = gamma*F0^2*S = -1*(1/4)*21                    = -21/4
    l = -F0^2*gamma^2                                 = -1/4
    """
    a, b, c, d, e = Fr(-441, 8), Fr(189), Fr(441, 4), Fr(54), Fr(-2)
    f, g, h, i = Fr(-567, 4), Fr(-927, 2), Fr(-120), Fr(-6)
    j, k, l = Fr(-441, 16), Fr(-21, 4), Fr(-1, 4)
    combos = [
        a * a + f * f,                                    # A^10
        2 * a * b,                                        # A^9
        b * b + 2 * a * c + 2 * f * g,                    # A^8
        2 * b * c + 2 * a * d + 2 * f * h,                # A^7
        c * c + 2 * b * d + 2 * a * e + 2 * f * i + g * g,  # A^6
        2 * e * d + 2 * b * e + 2 * g * h,                # A^5 (as printed: "2ed + 2be")
        d * d + j + h * h + 2 * c * e + 2 * g * i,        # A^4
        2 * d * e + 2 * h * i,                            # A^3
        e * e + i * i + k,                                # A^2
        Fr(0),                                            # A^1
        l,                                                # A^0
    ]
    # The same numbers, written out: 1480437/64, -83349/4, 2479491/16, 69741, 3989133/16,
    # 110268, 358551/16, 1224, 139/4, 0, -1/4.
    assert combos == [Fr(1480437, 64), Fr(-83349, 4), Fr(2479491, 16), Fr(69741), Fr(3989133, 16),
                      Fr(110268), Fr(358551, 16), Fr(1224), Fr(139, 4), Fr(0), Fr(-1, 4)]
    return np.array([float(x) for x in combos])


def test_coefficients_match_hand_computation():
    got = paper_coefficients({**POINT, "F": float(F0)})
    assert got.shape == (11,)
    np.testing.assert_allclose(got, hand_coefficients(), rtol=1e-13, atol=0)


def test_roots_are_the_positive_real_roots_of_the_hand_polynomial():
    want = hand_coefficients()
    roots = paper_polynomial(POINT, "F", [float(F0)], max_roots=10)["A"]
    assert roots.shape == (1, 10)
    r = roots[0][~np.isnan(roots[0])]
    # independent count: sign changes of the hand polynomial on a fine grid of A > 0
    grid = np.linspace(1e-6, 5.0, 200001)
    vals = np.polyval(want, grid)
    crossings = grid[:-1][np.sign(vals[:-1]) != np.sign(vals[1:])]
    assert r.size == crossings.size >= 1
    np.testing.assert_allclose(r, crossings, atol=5e-5)
    assert np.all(np.diff(r) > 0)
    assert np.all(np.isnan(roots[0][r.size:]))
    # beyond 5 the polynomial keeps the sign of its leading coefficient
    assert np.polyval(want, 5.0) > 0 and want[0] > 0


def test_axis_shapes_and_padding():
    F = np.linspace(0.0, 1.0, 5)
    fig1 = dict(alpha=0.0, beta=0.5, k1=0.5, k2=0.5, mu=0.5, **{"lambda": 1.0}, Omega=1.0, eps=1.0, gamma=-1.0)
    out = paper_polynomial(fig1, "F", F, max_roots=4)["A"]
    assert out.shape == (5, 4)
    for n, f in enumerate(F):
        c = paper_coefficients({**fig1, "F": f})
        r = out[n][~np.isnan(out[n])]
        assert np.all(r > 0)
        if r.size:  # each reported root is a root of Eq. 8 at that F
            assert np.all(np.abs(np.polyval(c, r)) <= 1e-8 * np.polyval(np.abs(c), r))


@pytest.mark.parametrize(
    "params, axis, values, field",
    [
        ({}, "nonsense", [1.0], "'nonsense'"),
        ({}, "F", [1.0, np.nan], "'F'"),
        ({}, "Omega", [1.0, 0.0], "'Omega'"),
        ({"gamma": np.nan}, "F", [1.0], "'gamma'"),
    ],
)
def test_bad_input_names_the_field(params, axis, values, field):
    with pytest.raises(ValueError, match=field):
        paper_polynomial(params, axis, values)
