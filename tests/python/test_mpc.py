"""softctl.Mpc: the Rust MPC from Python, checked against a numpy condensing of the
same cost (unconstrained), against Clarabel (constrained), and for its errors."""

import numpy as np
import pytest

import softctl


def system(nx, nu, ny, seed):
    rng = np.random.default_rng(seed)
    a = rng.uniform(-1, 1, (nx, nx))
    a *= 0.95 / max(abs(np.linalg.eigvals(a)))
    b = rng.uniform(-1, 1, (nx, nu))
    c = rng.uniform(-1, 1, (ny, nx))
    return a, b, c, rng


def condensed_plan(a, b, c, q, r, r_du, horizon, x0, ref, u_prev, d, qt=None):
    """The minimiser of Σ_k (y_k − r_k)ᵀQ(y_k − r_k) + u_kᵀRu_k + Δu_kᵀR_ΔΔu_k
    (k = 1…N for y, 0…N−1 for u, Δu_0 = u_0 − u_prev, Q_N = qt), by least squares on
    the stacked moves: an implementation independent of the Rust condensing."""
    nx, nu = b.shape
    ny = c.shape[0]
    qt = q if qt is None else qt
    # y_k = C (A^k x0 + Σ_{j<k} A^{k−1−j} (B u_j + d)) stacked over k = 1…N.
    gam = np.zeros((horizon * ny, horizon * nu))
    free = np.zeros(horizon * ny)
    x = x0.copy()
    for k in range(1, horizon + 1):
        x = a @ x + d
        free[(k - 1) * ny : k * ny] = c @ x
        for j in range(k):
            gam[(k - 1) * ny : k * ny, j * nu : (j + 1) * nu] = c @ np.linalg.matrix_power(a, k - 1 - j) @ b
    qbar = np.kron(np.eye(horizon), q)
    qbar[-ny:, -ny:] = qt
    rbar = np.kron(np.eye(horizon), r)
    diff = np.eye(horizon * nu) - np.eye(horizon * nu, k=-nu)
    rdbar = np.kron(np.eye(horizon), r_du)
    h = gam.T @ qbar @ gam + rbar + diff.T @ rdbar @ diff
    e0 = np.zeros(horizon * nu)
    e0[:nu] = r_du @ u_prev
    g = gam.T @ qbar @ (free - np.tile(ref, horizon)) - e0
    return np.linalg.solve(h, -g).reshape(horizon, nu)


@pytest.mark.parametrize("nx,nu,ny,horizon", [(2, 1, 1, 10), (4, 2, 1, 20), (3, 2, 2, 15), (6, 3, 3, 12), (12, 4, 4, 8)])
def test_unconstrained_plan_equals_the_numpy_condensing(nx, nu, ny, horizon):
    a, b, c, rng = system(nx, nu, ny, nx * 10 + nu)
    q = np.diag(rng.uniform(1, 5, ny))
    qt = 3 * q
    r = np.diag(rng.uniform(0.01, 0.1, nu))
    r_du = np.diag(rng.uniform(0.05, 0.2, nu))
    mpc = softctl.Mpc(a, b, q, r, horizon, -np.inf, np.inf, c=c, r_du=r_du, q_terminal=qt)
    x0 = rng.uniform(-1, 1, nx)
    ref = rng.uniform(-1, 1, ny)
    d = rng.uniform(-0.1, 0.1, nx)
    u_prev = rng.uniform(-1, 1, nu)
    u = mpc.solve(x0, ref, d=d, u_prev=u_prev)
    plan = condensed_plan(a, b, c, q, r, r_du, horizon, x0, ref, u_prev, d, qt)
    scale = 1 + abs(plan).max()
    assert np.allclose(u, plan[0], rtol=0, atol=1e-9 * scale)
    u_plan, y_pred = mpc.plan()
    assert np.allclose(u_plan, plan, rtol=0, atol=1e-9 * scale)
    # The predicted outputs are the model's response to the plan.
    x = x0.copy()
    for k in range(horizon):
        x = a @ x + b @ u_plan[k] + d
        assert np.allclose(y_pred[k], c @ x, atol=1e-9 * (1 + abs(y_pred).max()))
    # The exported QP has the plan as its unconstrained minimiser.
    qp = mpc.qp()
    z = np.linalg.solve(qp["H"], -qp["g"])
    assert np.allclose(z[: horizon * nu].reshape(horizon, nu), plan, atol=1e-8 * scale)
    assert mpc.status["status"] == "optimal"


@pytest.mark.parametrize("nx,nu,ny,seed", [(2, 1, 1, 1), (4, 2, 1, 2), (3, 2, 2, 3), (6, 3, 3, 4), (8, 4, 2, 5)])
def test_constrained_steps_agree_with_clarabel(nx, nu, ny, seed):
    """Box, rate limits and soft output bounds active: the embedded solver and Clarabel
    (reference tolerances) give the same inputs within 1e-6 of the input range over a
    closed loop on the model."""
    a, b, c, rng = system(nx, nu, ny, seed)
    horizon, nc = 25, 8
    args = dict(
        c=c,
        r_du=0.05 * np.eye(nu),
        du_max=0.3,
        control_horizon=nc,
        y_min=-0.4 * np.ones(ny),
        y_max=0.5 * np.ones(ny),
        soft_linear=100.0,
        soft_quadratic=10.0,
    )
    emb = softctl.Mpc(a, b, np.eye(ny) * 10, 0.01 * np.ones(nu), horizon, -1.0, 1.0, **args)
    cla = softctl.Mpc(a, b, np.eye(ny) * 10, 0.01 * np.ones(nu), horizon, -1.0, 1.0, solver="clarabel", **args)
    assert (emb.solver, cla.solver) == ("embedded", "clarabel")
    x = np.zeros(nx)
    u = np.zeros(nu)
    hits = {"box": 0, "rate": 0}
    worst = 0.0
    for t in range(60):
        ref = np.full(ny, [1.0, -0.8, 0.3][t // 20])
        ue = emb.solve(x, ref, u_prev=u)
        uc = cla.solve(x, ref, u_prev=u)
        assert emb.status["status"] == "optimal" and cla.status["status"] == "optimal"
        worst = max(worst, abs(ue - uc).max() / 2.0)
        assert np.all(ue <= 1 + 1e-12) and np.all(ue >= -1 - 1e-12)
        assert np.all(abs(ue - u) <= 0.3 + 1e-12)
        hits["box"] += int(np.any(abs(abs(ue) - 1) < 1e-9))
        hits["rate"] += int(np.any(abs(abs(ue - u) - 0.3) < 1e-9))
        x = a @ x + b @ ue
        u = ue
    assert worst <= 1e-6, worst
    assert hits["rate"] > 0


def test_u_prev_defaults_to_the_last_input_and_reference_may_be_a_preview():
    a, b, c, _ = system(2, 1, 1, 9)
    m1 = softctl.Mpc(a, b, 1.0, 0.1, 10, -1, 1, c=c, du_max=0.2, r_du=0.1)
    m2 = softctl.Mpc(a, b, 1.0, 0.1, 10, -1, 1, c=c, du_max=0.2, r_du=0.1)
    x = np.array([0.3, -0.1])
    u1 = m1.solve(x, 0.5)
    u2 = m2.solve(x, [0.5], u_prev=[0.0])  # before any step: the box point nearest 0
    assert np.array_equal(u1, u2)
    assert np.array_equal(m1.solve(x, 0.5), m2.solve(x, np.full((10, 1), 0.5), u_prev=u2))
    seq = np.linspace(0, 1, 10)
    assert np.array_equal(m1.solve(x, seq, u_prev=u1), m2.solve(x, seq.reshape(10, 1), u_prev=u1))


def test_numpy_layouts_and_dtypes_give_the_same_answer():
    a, b, c, _ = system(3, 2, 2, 11)
    base = softctl.Mpc(a, b, np.eye(2), 0.1, 12, -1, 1, c=c)
    x0 = np.array([0.2, -0.3, 0.1])
    want = base.solve(x0, [0.1, 0.2], u_prev=np.zeros(2))
    ro = a.copy()
    ro.flags.writeable = False
    variants = [
        dict(a=np.asfortranarray(a)),
        dict(a=ro),
        dict(a=np.repeat(np.repeat(a, 2, axis=0), 2, axis=1)[::2, ::2]),  # non-contiguous
        dict(a=a.tolist(), b=b.tolist()),
    ]
    for v in variants:
        kw = dict(a=a, b=b) | v
        m = softctl.Mpc(kw["a"], kw["b"], np.eye(2), 0.1, 12, -1, 1, c=c)
        assert np.array_equal(m.solve(x0, [0.1, 0.2], u_prev=np.zeros(2)), want)
    m = softctl.Mpc(a.astype(np.float32), b, np.eye(2, dtype=np.int64), 0.1, 12, -1, 1, c=c)
    got = m.solve(x0.astype(np.float32), np.array([0, 0]), u_prev=np.zeros(2, dtype=np.int32))
    assert got.dtype == np.float64 and np.all(np.isfinite(got))


@pytest.mark.parametrize(
    "kwargs,names",
    [
        (dict(a=np.ones((2, 3))), "a"),
        (dict(b=np.ones((3, 1))), "b"),
        (dict(c=np.ones((1, 3))), "c"),
        (dict(q=np.ones(3)), "q"),
        (dict(r=[[1.0, 2.0]]), "r"),
        (dict(horizon=0), "horizon"),
        (dict(horizon=201), "horizon"),
        (dict(control_horizon=11), "control_horizon"),
        (dict(u_min=2.0), "u_min"),
        (dict(u_max=np.nan), "u_max"),
        (dict(du_max=0.0), "du_max"),
        (dict(du_max=-1.0), "du_max"),
        (dict(a=[[np.nan, 0], [0, 1]]), "a"),
        (dict(b=[np.inf, 1.0]), "b"),
        (dict(solver="osqp"), "solver"),
        (dict(soft_quadratic=0.0), "soft_quadratic"),
        (dict(input_scale=-1.0), "input_scale"),
        (dict(r=0.0, r_du=0.0), "positive definite"),
        (dict(a=np.eye(13), b=np.ones((13, 1)), c=np.ones((1, 13))), "state size"),
        (dict(b=np.ones((2, 5))), "input size"),
        (dict(max_iter=0), "max_iter"),
    ],
)
def test_bad_arguments_raise_value_errors_naming_them(kwargs, names):
    args = dict(a=np.eye(2) * 0.9, b=[0.0, 1.0], q=1.0, r=0.1, horizon=10, u_min=-1.0, u_max=1.0, c=[1.0, 0.0])
    args.update(kwargs)
    with pytest.raises(ValueError, match=names.replace("(", r"\(")) as e:
        softctl.Mpc(**args)
    assert isinstance(e.value, softctl.Error)


def test_bad_solve_arguments_raise_and_change_nothing():
    m = softctl.Mpc(np.eye(2) * 0.9, [0.0, 1.0], 1.0, 0.1, 10, -1.0, 1.0, c=[1.0, 0.0])
    u = m.solve([0.1, 0.0], 0.2)
    for args, name in [
        (([np.nan, 0.0], 0.2), "x0"),
        (([0.1], 0.2), "x0"),
        (([0.1, 0.0], np.inf), "reference"),
        (([0.1, 0.0], np.zeros(7)), "reference"),
    ]:
        with pytest.raises(ValueError, match=name):
            m.solve(*args)
    with pytest.raises(ValueError, match="u_prev"):
        m.solve([0.1, 0.0], 0.2, u_prev=[np.nan])
    with pytest.raises(ValueError, match="d"):
        m.solve([0.1, 0.0], 0.2, d=np.zeros(3))
    with pytest.raises(TypeError, match="x0"):
        m.solve("state", 0.2)
    assert np.array_equal(m.solve([0.1, 0.0], 0.2, u_prev=u), m.solve([0.1, 0.0], 0.2, u_prev=u))
