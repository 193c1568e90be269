"""End-to-end tests of the softctl Python wheel against closed forms and the Rust core."""

import math

import numpy as np
import pytest

import softctl


def test_carr_check_values_and_round_trip():
    lengths = softctl.carr_lengths([0.2, 0.0]) * 1000.0
    np.testing.assert_allclose(lengths, [541.58, 541.58, 571.36, 571.36], atol=0.005)
    theta = np.array([0.13, -0.21])
    np.testing.assert_allclose(softctl.carr_angles(softctl.carr_lengths(theta)), theta, atol=1e-9)


def test_zoh_matches_the_double_integrator_closed_form():
    h = 0.3
    ad, bd, dd = softctl.zoh([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [0.0, -9.81], h)
    np.testing.assert_allclose(ad, [[1.0, h], [0.0, 1.0]], atol=1e-12)
    np.testing.assert_allclose(bd[:, 0], [h * h / 2, h], atol=1e-12)
    np.testing.assert_allclose(dd, [-9.81 * h * h / 2, -9.81 * h], atol=1e-12)


def test_grub_paper_form_reproduces_the_derivative():
    g = softctl.Grub()
    assert abs(g.inertia - 0.1) < 0.005
    x = np.array([0.1, 0.2, 5 * softctl.PA_PER_PSI, 3 * softctl.PA_PER_PSI])
    u = np.array([7 * softctl.PA_PER_PSI, 2 * softctl.PA_PER_PSI])
    a, b, d = g.paper_form(x)
    np.testing.assert_allclose(a @ x + b @ u + d, g.derivative(x, u), rtol=1e-12)


def test_king_louie_payload_adds_m_j_transpose_j():
    arm = softctl.KingLouie()
    q = np.array([0.3, -0.5, 0.8, 0.2])
    m0 = arm.mass_matrix(q)
    arm.payload_kg = 3 * softctl.KG_PER_LB
    m1 = arm.mass_matrix(q)
    # Finite-difference Jacobian of the end effector, independent of the Rust Jacobian.
    eps = 1e-6
    jac = np.column_stack(
        [(arm.end_effector(q + eps * e) - arm.end_effector(q - eps * e)) / (2 * eps) for e in np.eye(4)]
    )
    np.testing.assert_allclose(m1 - m0, arm.payload_kg * jac.T @ jac, atol=1e-8)
    assert "<robot name=\"king_louie\">" in arm.urdf()


def test_default_run_tracks_its_steps_and_its_log_reads_in_python(tmp_path):
    from mcap.reader import make_reader
    import json

    path = tmp_path / "run.mcap"
    r = softctl.run_default(seed=3, mcap_path=path)
    with open(path, "rb") as f:
        states = [
            (message.log_time, json.loads(message.data))
            for _, channel, message in make_reader(f).iter_messages(topics=["/grub/state"])
        ]
    assert len(states) == len(r["t"])
    log_time, state = states[500]
    assert log_time == round(r["t"][500] * 1e9)
    assert state["q_rad"] == r["q"][500]
    assert r["q"].shape == r["t"].shape == r["q_goal"].shape
    assert r["u"].shape == (len(r["t"]), 2)
    assert r["goal_error_deg"] < 0.5
    assert math.isfinite(r["rms_deg"])


def test_run_grub_mrac_cuts_the_goal_error_of_a_wrong_model():
    nominal = softctl.run_grub("mpc", model_inertia=0.01, goals_deg=[0, 20, -20], seed=2)
    adaptive = softctl.run_grub("mrac-mpc", model_inertia=0.01, goals_deg=[0, 20, -20], seed=2)
    assert nominal["controller"] == "Nominal MPC" and adaptive["controller"] == "MRAC/MPC"
    assert nominal["x"].shape == (len(nominal["t"]), 4)
    assert np.all(np.isnan(nominal["inertia_estimate"]))
    assert adaptive["goal_error_deg"] < nominal["goal_error_deg"]
    assert np.any(adaptive["omega"] != 0.0)


@pytest.mark.parametrize(
    "call, exc, words",
    [
        (lambda: softctl.carr_lengths([0.1, 0.2, 0.3]), ValueError, "theta must have shape (2,)"),
        (lambda: softctl.carr_lengths([float("nan"), 0.0]), ValueError, "theta must be finite"),
        (lambda: softctl.carr_angles([0.5, -1.0, 0.5, 0.5]), ValueError, "lengths"),
        (lambda: softctl.Grub(payload_kg=-1.0), ValueError, "payload_kg"),
        (lambda: softctl.Grub().simulate([0, 0, 0, 0], [0, 0], duration=0.0), ValueError, "duration"),
        (lambda: softctl.zoh([[1.0, 2.0, 3.0]], [[1.0]], [0.0], 0.1), ValueError, "a"),
        (lambda: softctl.carr_lengths("abc"), TypeError, "theta must be an array of floats"),
        (lambda: softctl.run_grub("lqr"), ValueError, "controller must be one of"),
        (lambda: softctl.run_grub(model_inertia=-1.0), ValueError, "model_inertia"),
        (lambda: softctl.run_grub(goals_deg=[0.0, 500.0]), ValueError, "goals_deg"),
    ],
)
def test_bad_arguments_raise_clear_python_errors(call, exc, words):
    with pytest.raises(exc) as info:
        call()
    assert words in str(info.value)


def test_run_takes_a_shipped_name_a_toml_string_or_a_dict(tmp_path):
    names = [n for n, _ in softctl.scenarios()]
    assert "grub/default" in names and "king_louie/pick_place_nominal" in names
    short = ["duration_s=4.0", f"log.path={str(tmp_path / 'grub.mcap')!r}".replace("'", '"')]
    by_name = softctl.run("grub/default", overrides=short)
    assert by_name.robot == "grub" and by_name.controller == "Nominal MPC"
    assert len(by_name.t) == 80
    q = by_name.channels["/grub/state"]["q_rad"]
    assert q.shape == by_name.t.shape
    assert by_name.log.endswith("grub.mcap")
    text = """
robot = "grub"
duration_s = 4.0
[controller]
kind = "mpc"
[reference]
kind = "steps"
goals_deg = [0, 20]
hold_s = 2.0
"""
    from_text = softctl.run(text, log=False)
    from_dict = softctl.run(
        {
            "robot": "grub",
            "duration_s": 4.0,
            "controller": {"kind": "mpc"},
            "reference": {"kind": "steps", "goals_deg": [0, 20], "hold_s": 2.0},
        },
        log=False,
    )
    np.testing.assert_array_equal(from_text.channels["/grub/input"]["p_plus_des_pa"],
                                  from_dict.channels["/grub/input"]["p_plus_des_pa"])
    assert from_text.metrics["steps"] == 2.0
    assert 'robot = "grub"' in from_text.scenario
    assert from_text.log is None


def test_a_wrong_scenario_is_a_value_error_naming_the_key():
    with pytest.raises(ValueError) as info:
        softctl.run({"robot": "grub", "controller": {"kind": "mpc"},
                     "reference": {"kind": "steps", "goals_deg": [0], "hold_s": -1.0}}, log=False)
    assert "reference.hold_s" in str(info.value)
    with pytest.raises(ValueError) as info:
        softctl.run("grub/default", overrides=["plant.payload_kg=-1"], log=False)
    assert "plant.payload" in str(info.value)
    with pytest.raises(TypeError):
        softctl.run(42)


def test_a_log_that_cannot_be_written_is_an_os_error(tmp_path):
    import os
    if os.path.exists("/dev/full"):
        with pytest.raises(OSError) as info:
            softctl.run_grub(goals_deg=[0, 10], hold_s=1.0, mcap_path="/dev/full")
        assert "No space left on device" in str(info.value)
