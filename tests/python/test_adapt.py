"""softctl.Mrac, Rls, Ilc, Pso and identify_pam against closed forms and numpy
re-implementations of the same laws."""

import math

import numpy as np
import pytest

import softctl


def test_rls_with_no_forgetting_is_the_regularised_least_squares_solution():
    rng = np.random.default_rng(3)
    theta_true = np.array([0.7, -1.3, 2.1])
    theta0 = np.array([0.1, 0.1, 0.1])
    p0 = 50.0
    rls = softctl.Rls(theta0, forgetting=1.0, initial_covariance=p0, trace_max=1e9)
    phis = rng.normal(size=(40, 3))
    ys = phis @ theta_true + 0.01 * rng.normal(size=40)
    for phi, y in zip(phis, ys):
        err, status = rls.update(phi, y)
        assert status == "ok"
    # argmin Σ (y − φᵀθ)² + |θ − θ₀|²/p₀, the exact meaning of RLS with λ = 1, P₀ = p₀I.
    want = np.linalg.solve(phis.T @ phis + np.eye(3) / p0, phis.T @ ys + theta0 / p0)
    assert np.allclose(rls.estimate, want, rtol=0, atol=1e-10)
    assert np.allclose(rls.covariance, np.linalg.inv(phis.T @ phis + np.eye(3) / p0), atol=1e-12)
    # A NaN sample changes nothing.
    before = rls.estimate.copy()
    assert rls.update([np.nan, 0, 0], 1.0)[1] == "held"
    assert np.array_equal(rls.estimate, before)


def test_rls_refuses_bad_settings():
    for kwargs, word in [
        (dict(theta0=np.zeros(9)), "theta0"),
        (dict(theta0=[np.nan]), "theta0"),
        (dict(theta0=[0.0], forgetting=1.5), "forgetting"),
        (dict(theta0=[0.0], initial_covariance=-1.0), "initial_covariance"),
        (dict(theta0=[0.0], guard="none"), "guard"),
    ]:
        with pytest.raises(ValueError, match=word):
            softctl.Rls(**kwargs)
    with pytest.raises(ValueError, match="phi"):
        softctl.Rls([0.0, 0.0]).update([1.0], 0.0)


def mrac_reference(gamma, sigma, alpha, dt, deadband, goals, qs, phis):
    """Eq 8–11 as the module documents their discretisation, in numpy."""
    theta = np.zeros_like(gamma)
    q_ref = None
    decay = np.exp(-alpha * dt)
    out = []
    for goal, q, phi in zip(goals, qs, phis):
        if q_ref is None:
            q_ref = q.copy()
        e = q_ref - q
        for l in range(gamma.shape[1]):
            if abs(e[l]) >= deadband:
                theta[:, l] = (theta[:, l] + dt * gamma[:, l] * phi[:, l] * e[l]) / (1 + dt * sigma[:, l] * abs(e[l]))
        out.append((theta * phi).sum(axis=0))
        q_ref = goal + (q_ref - goal) * decay
    return np.array(out), theta


def test_mrac_is_eq_8_to_11_as_documented():
    rng = np.random.default_rng(5)
    j, l = 3, 2
    gamma = rng.uniform(0.5, 2.0, (j, l))
    sigma = rng.uniform(0.0, 0.5, (j, l))
    alpha = np.array([1.5, 0.7])
    dt, deadband = 0.01, 0.02
    mrac = softctl.Mrac(gamma, sigma=sigma, alpha=alpha, dt=dt, deadband=deadband)
    goals = np.tile([0.5, -0.3], (200, 1))
    qs = 0.1 * rng.normal(size=(200, l))
    phis = rng.normal(size=(200, j, l))
    got = np.array([mrac.step(g, q, p)[0] for g, q, p in zip(goals, qs, phis)])
    want, theta = mrac_reference(gamma, sigma, alpha, dt, deadband, goals, qs, phis)
    assert np.allclose(got, want, rtol=0, atol=1e-12)
    assert np.allclose(mrac.theta, theta, rtol=0, atol=1e-12)
    assert mrac.shape == (j, l)


def test_mrac_bounds_saturate_and_nan_holds():
    mrac = softctl.Mrac([1e5], sigma=0.0, dt=0.01, deadband=0.0, theta_max=0.5)
    mrac.step([1.0], [0.0], [1.0])
    omega, status = mrac.step([1.0], [0.0], [1.0])
    assert status == "saturated" and mrac.theta[0, 0] == 0.5
    held, status = mrac.step([1.0], [np.nan], [1.0])
    assert status == "held" and np.array_equal(held, omega)
    with pytest.raises(ValueError, match="phi"):
        mrac.step([1.0], [0.0], [1.0, 2.0])
    with pytest.raises(ValueError, match="gamma"):
        softctl.Mrac(np.ones((9, 1)))
    with pytest.raises(ValueError, match="gamma"):
        softctl.Mrac([-1.0])


def test_ilc_learns_a_static_plant_by_its_recursion():
    """y = 0.5 u: u_{j+1}(t) = clip(u_j(t) + p (s(t) − y_j(t)), 0, 10), in numpy."""
    n, p = 8, 1.2
    s = np.linspace(1.0, 3.0, n)
    ilc = softctl.Ilc(n, gain=p)
    u_ref = np.zeros(n)
    y = 0.0
    for it in range(6):
        seen, measured = [], []
        for t in range(n):
            # y(t) is what the input of sample t − 1 produced (one sample of delay).
            measured.append(y)
            u, status = ilc.step(s[t], y)
            seen.append(u)
            y = 0.5 * u
        assert np.allclose(seen, u_ref, atol=1e-12), it
        u_ref = np.clip(u_ref + p * (s - np.array(measured)), 0.0, 10.0)
    assert ilc.iteration == 6 and len(ilc) == n
    assert np.allclose(ilc.input, u_ref, atol=1e-12)
    with pytest.raises(ValueError, match="length"):
        softctl.Ilc(0)
    with pytest.raises(ValueError, match="pole"):
        softctl.Ilc(4, q_filter_pole=1.0)


def test_pso_minimises_and_counts_its_evaluations():
    calls = []

    def rosen(x):
        calls.append(1)
        return float(100 * (x[1] - x[0] ** 2) ** 2 + (1 - x[0]) ** 2)

    pso = softctl.Pso([[-5, 5], [-5, 5]], swarm=40, iterations=300, seed=2, variant="constriction")
    best, cost = pso.minimize(rosen)
    assert cost < 1e-8 and np.allclose(best, [1, 1], atol=1e-3)
    assert len(calls) == 40 * 300
    again, cost2 = pso.minimize(rosen)
    assert np.array_equal(best, again) and cost == cost2  # a fresh swarm, same seed
    other, _ = softctl.Pso([[-5, 5], [-5, 5]], swarm=40, iterations=300, seed=3, variant="constriction").minimize(rosen)
    assert not np.array_equal(best, other)


def test_a_rust_fitness_by_name_is_the_same_swarm_as_its_python_twin():
    pso = softctl.Pso(np.tile([-3.0, 3.0], (4, 1)), swarm=25, iterations=60, seed=4, variant="constriction")

    def sphere(x):
        s = 0.0
        for v in x:
            s += v * v
        return s

    rust_x, rust_cost = pso.minimize("sphere")
    py_x, py_cost = pso.minimize(sphere)
    assert np.array_equal(rust_x, py_x) and rust_cost == py_cost
    with pytest.raises(ValueError, match="sphere"):
        pso.minimize("ackley")


def test_pso_errors():
    pso = softctl.Pso([[0, 1]], swarm=5, iterations=3)
    with pytest.raises(ZeroDivisionError):
        pso.minimize(lambda x: 1 / 0)
    with pytest.raises(TypeError, match="float"):
        pso.minimize(lambda x: "cheap")
    with pytest.raises(TypeError, match="callable"):
        pso.minimize(3)
    for kwargs, word in [
        (dict(bounds=[[1, 0]]), "bounds"),
        (dict(bounds=np.zeros((9, 2)) + [0, 1]), "bounds"),
        (dict(bounds=[[0, 1]], swarm=0), "swarm"),
        (dict(bounds=[[0, 1]], iterations=0), "iterations"),
        (dict(bounds=[[0, 1]], variant="ring"), "variant"),
    ]:
        with pytest.raises(ValueError, match=word):
            softctl.Pso(**kwargs)


def eq8_data(p1, p2, p3, seconds=40.0, dt=0.01, muscles=4):
    """Noise-free Eq 8 responses to paper B's 0.05 Hz, 2 V excitation, by the exact
    zero-order hold (matrix exponential by scaling and squaring of its series)."""
    a = np.array([[0.0, 1.0], [-p1, -p2]])
    b = np.array([0.0, p3])
    m = np.zeros((3, 3))
    m[:2, :2] = a * dt
    m[:2, 2] = b * dt
    e = np.eye(3)
    term = np.eye(3)
    small = m / 2**10
    for k in range(1, 20):
        term = term @ small / k
        e = e + term
    for _ in range(10):
        e = e @ e
    ad, bd = e[:2, :2], e[:2, 2]
    t = np.arange(int(round(seconds / dt))) * dt
    volts = np.empty((len(t), muscles))
    lengths = np.empty((len(t), muscles))
    for i in range(muscles):
        sign = 1 if i < 2 else -1
        v = sign * 2.0 * np.sin(2 * math.pi * 0.05 * t)
        x = np.zeros(2)
        for k in range(len(t)):
            lengths[k, i] = x[0]
            volts[k, i] = v[k]
            x = ad @ x + bd * v[k]
    return t, volts, lengths


def test_identify_pam_recovers_eq_8_parameters_from_noise_free_data():
    t, volts, lengths = eq8_data(0.5475, 0.1874, 0.4432)
    fit = softctl.identify_pam(t, volts, lengths)
    for key, want in [("p1", 0.5475), ("p2", 0.1874), ("p3", 0.4432)]:
        assert abs(fit[key] - want) / want < 0.01, (key, fit)
    assert fit["evaluations"] == 50 * 300
    dual = softctl.identify_pam(t, volts, lengths, model="dual", budget="paper")
    assert set(dual) == {"upper", "lower"} and dual["upper"]["evaluations"] == 50 * 20
    with pytest.raises(ValueError, match="uniformly"):
        softctl.identify_pam(t[::-1], volts, lengths)
    with pytest.raises(ValueError, match="lengths"):
        softctl.identify_pam(t, volts, lengths[:-1])
    with pytest.raises(ValueError, match="dual"):
        softctl.identify_pam(t, volts[:, :2], lengths[:, :2], model="dual")
    with pytest.raises(ValueError, match="budget"):
        softctl.identify_pam(t, volts, lengths, budget="huge")


def test_plant_step_and_linearize():
    kl = softctl.KingLouie(payload_kg=1.36)
    x = np.zeros(16)
    x[4:8] = [0.0, 0.3, 0.2, 0.1]
    x[8:] = 30_000.0
    u = np.full(8, 30_000.0)
    a, b, d = kl.linearize(x, u)
    assert np.allclose(a @ x + b @ u + d, kl.derivative(x, u), rtol=1e-12, atol=1e-6)
    dx = 1e-4 * np.eye(16)[5]
    fd = (kl.derivative(x + dx, u) - kl.derivative(x - dx, u)) / 2e-4
    assert np.allclose(a[:, 5], fd, rtol=1e-5, atol=1e-6)
    # 20 ms in 1 ms substeps equals twenty 1 ms steps.
    x20 = kl.step(x, u, 0.02)
    y = x.copy()
    for _ in range(20):
        y = kl.step(y, u, 0.001)
    assert np.allclose(x20, y, rtol=0, atol=1e-9 * (1 + abs(y).max()))
    g = softctl.Grub()
    xg = np.array([0.0, 0.1, 20_000.0, 10_000.0])
    assert np.allclose(g.step(xg, [1e4, 1e4], 0.5), g.simulate(xg, [1e4, 1e4], 0.5, steps=500), rtol=0, atol=1e-9)
    for bad in [0.0, -1.0, np.nan, 1e9]:
        with pytest.raises(ValueError, match="dt"):
            kl.step(x, u, bad)
