"""Python's cost per call beyond the Rust work it wraps, and run_many's use of the cores.

    python benches/python_overhead.py [--calls N]

For `Mpc.solve` and `Controller.step` the Rust work is timed inside the call
(`mpc.status["solve_time_s"]`, `ctrl.step_time_s`); the overhead of one call is its
wall time minus that, so machine noise in the solve itself cancels. Medians and p99
over N calls. `run_many` runs 16 King Louie pick-and-place scenarios on one thread and
on every core, side by side.
"""

import argparse
import os
import time

import numpy as np

import softctl


def percentiles(v):
    v = np.asarray(v) * 1e6
    return f"median {np.median(v):6.2f} µs  p99 {np.percentile(v, 99):6.2f} µs"


def mpc_overhead(calls):
    grub = softctl.Grub()
    x_op = np.array([0.0, 0.0, 40_000.0, 40_000.0])
    u_op = np.array([40_000.0, 40_000.0])
    a_c, b_c, d_c = grub.linearize(x_op, u_op)
    a, b, d = softctl.zoh(a_c, b_c, d_c, 0.02)
    mpc = softctl.Mpc(
        a, b, 100.0, 1e-12, 20, 0.0, 137_895.0, c=[0.0, 1.0, 0.0, 0.0], r_du=1e-9,
        du_max=8_000.0, control_horizon=8, input_scale=[1000.0, 1000.0],
    )
    x = x_op.copy()
    u = u_op.copy()
    wall, rust = [], []
    for k in range(calls):
        target = 0.3 if (k // 100) % 2 == 0 else -0.2
        t0 = time.perf_counter()
        u = mpc.solve(x, target, d=d, u_prev=u)
        wall.append(time.perf_counter() - t0)
        rust.append(mpc.status["solve_time_s"])
        x = a @ x + b @ u + d
    return np.array(wall), np.array(rust)


def controller_overhead(calls):
    ctrl = softctl.controller("king_louie/steps_nominal_3lb")
    ny, _, _ = ctrl.sizes
    y = np.zeros(ny)
    wall, rust = [], []
    for k in range(calls):
        t0 = time.perf_counter()
        ctrl.step(k * ctrl.dt, y)
        wall.append(time.perf_counter() - t0)
        rust.append(ctrl.step_time_s)
    return np.array(wall), np.array(rust)


def run_many_scaling():
    scenarios = ["king_louie/pick_place_nominal"] * 16
    t0 = time.perf_counter()
    softctl.run_many(scenarios, log=False, jobs=1)
    one = time.perf_counter() - t0
    t0 = time.perf_counter()
    softctl.run_many(scenarios, log=False)
    every = time.perf_counter() - t0
    return one, every


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--calls", type=int, default=20_000)
    p.add_argument("--skip-run-many", action="store_true")
    args = p.parse_args()
    wall, rust = mpc_overhead(args.calls)
    print(f"Mpc.solve (Grub, N = 20, N_u = 8), {args.calls} calls")
    print(f"  wall      {percentiles(wall)}")
    print(f"  Rust      {percentiles(rust)}")
    print(f"  overhead  {percentiles(wall - rust)}")
    wall, rust = controller_overhead(args.calls // 4)
    print(f"Controller.step (king_louie/steps_nominal_3lb), {args.calls // 4} calls")
    print(f"  wall      {percentiles(wall)}")
    print(f"  Rust      {percentiles(rust)}")
    print(f"  overhead  {percentiles(wall - rust)}")
    if not args.skip_run_many:
        one, every = run_many_scaling()
        cores = os.cpu_count()
        print(f"run_many, 16 × king_louie/pick_place_nominal: 1 thread {one:.2f} s, {cores} threads {every:.2f} s, {one / every:.2f}×")


if __name__ == "__main__":
    main()
