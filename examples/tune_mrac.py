"""Tune the Grub's MRAC gains with Ray Tune: the adaptation time constant τ_a the designed
gains Γ are sized for (``controller.mrac.adaptation_time_s``) and the reference-model
rate α that minimise the mean q_goal error of MRAC/MPC over unknown payloads 0–3 lb.

    pip install "softctl[ray]" "ray[tune]"
    python examples/tune_mrac.py            # the full grid; prints the best gains

Each trial runs the shipped scenario ``grub/wrong_model_mrac_mpc`` (the controller's model
identified without the payload) once per payload (the closed loop in Rust, through the
wheel) and reports the mean q_goal error in degrees.
"""

import math
import tempfile

import softctl

SCENARIO = "grub/wrong_model_mrac_mpc"


def mean_goal_error_deg(tau, alpha, payloads_lb, scenario=SCENARIO):
    """Mean q_goal error (deg) of MRAC/MPC with the gains for τ_a and α over the payloads."""
    errors = []
    for lb in payloads_lb:
        run = softctl.run(
            scenario,
            log=False,
            overrides=[
                f"plant.payload_lb={lb!r}",
                f"controller.mrac.adaptation_time_s={tau!r}",
                f"controller.mrac.alpha_per_s={alpha!r}",
            ],
        )
        errors.append(math.degrees(run.metrics["goal_error_rad"]))
    return sum(errors) / len(errors)


def tune_mrac(taus, alphas, payloads_lb, storage=None):
    """Grid search of τ_a × α with Ray Tune; returns (best config, {(τ_a, α): error})."""
    import sys

    from ray import cloudpickle, tune

    # Ship this module's functions to the workers by value, so the trials run wherever
    # this file was imported from (a test, a notebook) without it on the workers' path.
    if __name__ != "__main__":
        cloudpickle.register_pickle_by_value(sys.modules[__name__])

    def trial(config):
        return {
            "mean_goal_error_deg": mean_goal_error_deg(
                config["tau"], config["alpha"], config["payloads_lb"]
            )
        }

    tuner = tune.Tuner(
        trial,
        param_space={
            "tau": tune.grid_search(list(taus)),
            "alpha": tune.grid_search(list(alphas)),
            "payloads_lb": list(payloads_lb),
        },
        tune_config=tune.TuneConfig(metric="mean_goal_error_deg", mode="min"),
        run_config=tune.RunConfig(
            storage_path=storage or tempfile.mkdtemp(prefix="softctl-tune-"), verbose=0
        ),
    )
    results = tuner.fit()
    table = {
        (r.config["tau"], r.config["alpha"]): r.metrics["mean_goal_error_deg"] for r in results
    }
    best = results.get_best_result().config
    return {"tau": best["tau"], "alpha": best["alpha"]}, table


if __name__ == "__main__":
    import ray

    ray.init(include_dashboard=False, log_to_driver=False)
    best, table = tune_mrac(
        taus=[3.0, 4.0, 6.0, 8.0, 16.0],
        alphas=[2.0, 5.0, 10.0],
        payloads_lb=[0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0],
    )
    for (tau, alpha), e in sorted(table.items(), key=lambda kv: kv[1]):
        print(f"τ_a = {tau:g} s, α = {alpha:g} 1/s: mean q_goal error {e:.3f}°")
    print("best:", best)
