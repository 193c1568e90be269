"""softctl.sweep(..., executor="ray") on a local Ray with two workers gives the local
executor's table, row for row."""

import os

import numpy as np
import pytest

import softctl

ray = pytest.importorskip("ray", reason="Ray is not installed (pip install softctl[ray])")

SWEEP = os.path.join(os.path.dirname(__file__), "..", "..", "sweeps", "grub_payload.toml")


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def assert_same_table(local, remote):
    """The same columns in the same order, and every cell the same (NaN where NaN)."""
    assert list(local.keys()) == list(remote.keys())
    for name in local.keys():
        a, b = np.asarray(local[name]), np.asarray(remote[name])
        if a.dtype.kind == "f":
            np.testing.assert_array_equal(a, b, err_msg=name)
        else:
            assert list(a) == list(b), name


def test_ray_and_local_sweeps_give_the_same_table_row_for_row(local_ray):
    local = softctl.sweep(SWEEP, jobs=2)
    remote = softctl.sweep(SWEEP, executor="ray")
    assert_same_table(local, remote)
    assert len(np.asarray(remote["point"])) == 26


def test_a_bad_point_fails_its_own_row_on_ray_too(local_ray):
    text = """
base = "grub/table1_nominal"
[[points]]
"plant.payload_lb" = 1.0
[[points]]
"plant.payload_lb" = -1.0
"""
    t = softctl.sweep(text, executor="ray")
    status = list(t["status"])
    assert status[0] == "ok" and "payload" in status[1], status
    assert np.isfinite(np.asarray(t["goal_error_rad"])[0])
    assert np.isnan(np.asarray(t["goal_error_rad"])[1])


def test_a_sweep_of_parts_runs_each_point_on_its_own_base_on_ray_too(local_ray, tmp_path):
    (tmp_path / "grub.toml").write_text(
        'base = "grub/table1_nominal"\n[grid]\n"plant.payload_lb" = [0.5, 2.0]\n'
    )
    (tmp_path / "carr.toml").write_text(
        'base = "carr/x_axis_mpc_single"\n[grid]\nduration_s = [2.0]\n'
    )
    (tmp_path / "both.toml").write_text('parts = ["grub.toml", "carr.toml"]\n')
    path = str(tmp_path / "both.toml")
    local = softctl.sweep(path, jobs=2)
    remote = softctl.sweep(path, executor="ray")
    assert list(local["sweep"]) == ["grub", "grub", "carr"]
    assert list(local["status"]) == ["ok"] * 3
    assert_same_table(local, remote)
    # Each robot's metrics on its own rows only.
    goal = np.asarray(local["goal_error_rad"])
    assert np.isfinite(goal[:2]).all() and np.isnan(goal[2])


def test_an_unknown_executor_is_a_value_error():
    with pytest.raises(ValueError, match="executor"):
        softctl.sweep(SWEEP, executor="dask")
