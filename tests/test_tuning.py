import math

import control
import numpy as np
import pytest

from mpc_landing.control import tuning as T
from mpc_landing.control.lqr import thesis_baseline_gains, thesis_lq_gains
from mpc_landing.model import AxisModel, arx_polynomials, plant32, thesis_axis_model


def test_scalar_lqr_closed_form():
    # x+ = a x + b u, J = sum q x^2 + r u^2: the DARE is a quadratic in P,
    # b^2 P^2 + (r - a^2 r - q b^2) P - q r = 0, whose positive root is P.
    a, b, q, r = 1.2, 0.5, 2.0, 3.0
    coeffs = [b * b, r - a * a * r - q * b * b, -q * r]
    P = max(np.roots(coeffs).real)
    K_ref = a * b * P / (r + b * b * P)
    K, Pc, E = T.dlqr([[a]], [[b]], [[q]], [[r]])
    assert K[0, 0] == pytest.approx(K_ref, rel=1e-10)
    assert Pc[0, 0] == pytest.approx(P, rel=1e-10)
    assert E[0] == pytest.approx(a - b * K_ref, rel=1e-10)


def test_python_control_scipy_and_riccati_iteration_agree():
    import control

    m = thesis_axis_model()
    for q, r in (((1, 1, 1), 10), ((10, 10, 10), 10), ((1, 50, 50), 10), ((100, 100, 100), 1)):
        Q, R = np.diag(q), np.array([[r]])
        K1, P1, E1 = T.dlqr(m.F, m.G, Q, R)
        K2, P2, E2 = control.dlqr(m.F, m.G, Q, R)  # (an independent implementation: slycot)
        K3, _, steps = T.riccati_iteration(m.F, m.G, Q, R)
        np.testing.assert_allclose(K1, K2, rtol=1e-8)
        np.testing.assert_allclose(P1, P2, rtol=1e-8)
        np.testing.assert_allclose(np.sort_complex(E1), np.sort_complex(E2), rtol=1e-8)
        np.testing.assert_allclose(K3, K2, rtol=1e-6)
        assert steps > 10


def test_arx_polynomials_match_python_control():
    import control

    from mpc_landing.model import AxisModel, arx_polynomials, vertical_model, x_axis_model

    t = thesis_axis_model()
    sub = AxisModel(t.F[:2, :2], t.G[:2], [[0.0, 1.0]], [[0.0]], t.Ts, "navdata")
    for m in (t, sub, x_axis_model(), vertical_model()):
        A, B = arx_polynomials(m)
        tf = control.tf(control.ss(m.F, m.G, m.C, m.D, m.Ts))
        den = np.squeeze(tf.den[0][0])
        num = np.atleast_1d(np.squeeze(tf.num[0][0])) / den[0]
        np.testing.assert_allclose(A, den / den[0], rtol=1e-10, atol=1e-14)
        # (python-control leaves 1e-15 of rounding where a coefficient is 0: atol 1e-12)
        np.testing.assert_allclose(B[len(B) - len(num):], num, rtol=1e-9, atol=1e-12)
        assert np.all(B[:len(B) - len(num)] == 0.0)


def test_thesis_sect_6_2_gains():
    g = thesis_lq_gains((100, 100, 100), 1.0)
    # Thesis Sect. 6.2: K1 = 8.7, K2 = 22.1, K3 = 8 (printed precision)
    assert round(g.K1, 1) == 8.7
    assert round(g.K2, 1) == 22.1
    assert round(g.K3) == 8


def test_lq_input_errors():
    m = thesis_axis_model()
    with pytest.raises(ValueError, match="R must be positive definite"):
        T.dlqr(m.F, m.G, np.eye(3), [[-1.0]])
    with pytest.raises(ValueError, match="Q must be 3x3"):
        T.dlqr(m.F, m.G, np.eye(2), [[1.0]])


def test_acker_against_python_control():
    m = thesis_axis_model()
    poles = [0.9, 0.95, 0.97]
    K = T.acker(m.F, m.G, poles)
    np.testing.assert_allclose(K.ravel(), np.ravel(control.acker(m.F, m.G, poles)), rtol=1e-8)
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(m.F - m.G @ K).real), poles,
                               atol=1e-8)


def test_baseline_is_a_triple_pole_with_K1_10():
    m = thesis_axis_model()
    K, p = T.pole_placement_baseline(m.F, m.G, 10.0)
    assert -K[0, 2] == pytest.approx(10.0, rel=1e-9)
    # Characteristic polynomial of F - G K equals (z - p)^3.
    np.testing.assert_allclose(np.poly(m.F - m.G @ K), np.poly([p, p, p]), atol=1e-9)
    # Derived by hand for this structure: (p - 1)^3 = -0.03 * 0.003 * Ts * K1.
    assert p == pytest.approx(1 - (0.03 * 0.003 * 0.033 * 10) ** (1 / 3), rel=1e-9)
    assert thesis_baseline_gains().K1 == pytest.approx(10.0)


def _brute_force_critical(A, B, K_max, n=200_000):
    """First gain on a fine grid where a root of A + K B leaves the unit circle."""
    A, B = T._poly_pad(A, B)
    Ks = np.linspace(K_max / n, K_max, n)
    lo, hi = 0, n - 1
    rho = lambda K: np.max(np.abs(np.roots(A + K * B)))  # noqa: E731
    assert rho(Ks[hi]) >= 1
    while hi - lo > 1:  # the unstable set is [K_PK, K_max] for these plants
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if rho(Ks[mid]) < 1 else (lo, mid)
    K = Ks[hi]
    r = np.roots(A + K * B)
    w = abs(np.angle(r[np.argmax(np.abs(r))]))
    return K, w


def test_alg3_against_brute_force():
    # A damped second-order plant with an oscillatory crossing.
    a1, a2, b1, b2 = -1.5, 0.7, 0.1, 0.05
    cp = T.critical_parameters_alg3(a1, a2, b1, b2, 1.0)
    K, w = _brute_force_critical([1, a1, a2], [0, b1, b2], 10.0)
    assert cp.K_PK == pytest.approx(K, rel=1e-3)
    assert cp.T_K == pytest.approx(2 * math.pi / w, rel=1e-2)
    robust = T.critical_parameters([1, a1, a2], [0, b1, b2], 1.0)
    assert robust.K_PK == pytest.approx(cp.K_PK, rel=1e-9)
    assert robust.T_K == pytest.approx(cp.T_K, rel=1e-9)


def test_alg3_nyquist_branch():
    # A crossing at z = -1 (d > 0 branch): T_K = 2 T0.
    A, B = [1, -0.2, 0.01], [0, 2.0, 0.5]
    cp = T.critical_parameters_alg3(A[1], A[2], B[1], B[2], 0.5)
    K, w = _brute_force_critical(A, B, 50.0)
    assert cp.T_K == pytest.approx(1.0)
    assert cp.K_PK == pytest.approx(K, rel=1e-3)
    assert T.critical_parameters(A, B, 0.5).K_PK == pytest.approx(cp.K_PK, rel=1e-9)


@pytest.mark.parametrize("which", ["drone", "plant32"])
def test_robust_method_against_brute_force(which):
    if which == "drone":
        A, B = arx_polynomials(thesis_axis_model())
        B, T0, K_max = -B, 0.033, 10.0
    else:
        (A, B), T0, K_max = plant32(), 1.0, 30.0
    cp = T.critical_parameters(A, B, T0)
    K, w = _brute_force_critical(A, B, K_max)
    assert cp.K_PK == pytest.approx(K, rel=1e-3)
    assert cp.T_K == pytest.approx(2 * math.pi * T0 / w, rel=1e-3)


def test_thesis_takahashi_values():
    m = thesis_axis_model()
    sub = AxisModel(m.F[:2, :2], m.G[:2], [[0, 1]], [[0]], m.Ts, "navdata")
    A, B = arx_polynomials(sub)
    cp = T.critical_parameters_alg3(A[1], A[2], -B[1], -B[2], m.Ts)
    g = T.takahashi_gains(cp.K_PK, cp.T_K, m.Ts)
    # Thesis Sect. 4.2: K_P = 256.2, T_I = 0.5, T_D = 0.1336 (printed precision).
    assert (round(g.K_P, 1), round(g.T_I, 1), round(g.T_D, 4)) == (256.2, 0.5, 0.1336)
    A3, B3 = arx_polynomials(m)
    cp3 = T.critical_parameters(A3, -B3, m.Ts)
    g3 = T.takahashi_gains(cp3.K_PK, cp3.T_K, m.Ts)
    # Thesis: K_P = 2.31, T_I = 6.08, T_D = 1.529, from critical parameters found by
    # simulation; ours are exact and agree within 0.2 % (see REPORT.md).
    assert g3.K_P == pytest.approx(2.31, rel=2e-3)
    assert g3.T_I == pytest.approx(6.08, rel=2e-3)
    assert g3.T_D == pytest.approx(1.529, rel=2e-3)


def test_takahashi_rules_closed_form():
    g = T.takahashi_gains(10.0, 2.0, 0.1)
    assert g.K_P == pytest.approx(0.6 * 10 * 0.95)
    assert g.T_I == pytest.approx(g.K_P * 2 / 12)
    assert g.T_D == pytest.approx(3 * 10 * 2 / (40 * g.K_P))
    with pytest.raises(ValueError):
        T.takahashi_gains(-1.0, 2.0, 0.1)


def test_delay_closed_loop_matches_integer_augmentation():
    m = thesis_axis_model()
    A_c, B_c = m.continuous()
    K = thesis_lq_gains((100, 100, 100), 1.0).as_K()
    for d in (0, 1, 4, 7):
        # Independent construction: x+ = F x + G u(k-d), u = -K x, shift register.
        n = 3
        M = np.zeros((n + d, n + d))
        M[:n, :n] = m.F
        if d == 0:
            M[:n, :n] -= m.G @ K
        else:
            M[:n, n + d - 1:n + d] = m.G
            M[n, :n] = -K
            for i in range(1, d):
                M[n + i, n + i - 1] = 1
        rho_ref = np.max(np.abs(np.linalg.eigvals(M)))
        rho = np.max(np.abs(np.linalg.eigvals(T.delayed_closed_loop(A_c, B_c, m.Ts, K,
                                                                     d * m.Ts))))
        assert rho == pytest.approx(rho_ref, abs=1e-9)


def test_delay_margin_brackets_integer_result():
    m = thesis_axis_model()
    A_c, B_c = m.continuous()
    K = thesis_lq_gains((100, 100, 100), 1.0).as_K()
    tau = T.delay_margin(A_c, B_c, m.Ts, K)
    # Integer-sample search (above): stable at 6 samples, unstable at 7.
    assert 6 * m.Ts < tau < 7 * m.Ts


def test_critical_parameters_single_frequency_path_is_np_polyval_bit_for_bit():
    """critical_parameters evaluates G at one frequency by Horner steps on 0-d arrays instead
    of np.polyval (its per-call set-up); against the same method written with np.polyval,
    the critical gain and period are equal to the last bit."""
    import math

    import scipy.optimize

    def reference(A, B, T0, grid):
        def G(w):
            zinv = np.exp(-1j * w)
            return np.polyval(B[::-1], zinv) / np.polyval(A[::-1], zinv)

        def radius(K):
            return float(np.max(np.abs(np.roots(A + K * B))))

        w = np.concatenate([np.geomspace(1e-7, 1e-2, grid // 4),
                            np.linspace(1e-2, math.pi, grid)])
        im = np.imag(G(w))
        cands = [scipy.optimize.brentq(lambda x: np.imag(G(x)), w[i], w[i + 1], xtol=1e-14)
                 for i in np.nonzero(np.sign(im[:-1]) * np.sign(im[1:]) < 0)[0]] + [math.pi]
        found = []
        for wc in cands:
            gc = G(wc)
            if np.isfinite(gc) and np.real(gc) < 0:
                K = -1.0 / np.real(gc)
                if radius(K * (1 - 1e-6)) < 1.0 <= radius(K * (1 + 1e-6)):
                    found.append((K, wc))
        K, wc = min(found)
        return float(K), float(2.0 * math.pi * T0 / wc)

    from mpc_landing.control.registry import _stc_si

    st = _stc_si().settings  # (the STC's prior: the landings' own ARX(3,3) estimate)
    rng = np.random.default_rng(2)
    compared = 0
    for _ in range(10):
        th = np.asarray(st.theta0) * (1 + 3e-6 * rng.normal(size=6))
        A = np.concatenate([[1.0], th[:3]])
        B = st.action * np.concatenate([[0.0], th[3:]])
        try:
            want = reference(A, B, st.T0, 2000)
        except ValueError:  # (min of nothing: no critical gain for this draw)
            continue
        cp = T.critical_parameters(A, B, st.T0, grid=2000)
        assert (cp.K_PK, cp.T_K) == want
        compared += 1
    assert compared >= 5
