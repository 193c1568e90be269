"""The Ray Tune example (examples/tune_mrac.py) on a small grid: every trial's score is
the mean q_goal error of the same runs made directly, and the best is the least."""

import os
import sys

import pytest

tune = pytest.importorskip("ray.tune", reason="Ray Tune is not installed (pip install 'ray[tune]')")
import ray  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "examples"))
import tune_mrac  # noqa: E402


def test_ray_tune_finds_the_least_mean_goal_error_on_a_small_grid(tmp_path):
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        best, table = tune_mrac.tune_mrac(
            taus=[4.0, 8.0], alphas=[5.0], payloads_lb=[0.0, 3.0], storage=str(tmp_path)
        )
    finally:
        ray.shutdown()
    assert set(table) == {(4.0, 5.0), (8.0, 5.0)}
    for (tau, alpha), score in table.items():
        assert score == tune_mrac.mean_goal_error_deg(tau, alpha, [0.0, 3.0])
    least = min(table, key=table.get)
    assert (best["tau"], best["alpha"]) == least
