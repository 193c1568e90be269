"""The embedded MPC solver against DAQP, OSQP and ProxQP on the same closed-loop QPs.

    pip install daqp osqp proxsuite scipy  # from PyPI, as their users install them
    python benches/qp_solvers.py [--steps N]

The QPs are the Grub's MPC (paper A's 1-DoF robot, 4 states, 2 inputs; N = 20,
N_u = 8; input box, rate limits and soft joint limits) along a closed loop of setpoint
steps, exported from `softctl.Mpc.qp()` one per step (`½ zᵀHz + gᵀz`, `lb ≤ z ≤ ub`,
`bl ≤ Az ≤ bu`, solver units). Each solver is set up as its users would for MPC:

- softctl: `Mpc.solve` (the Rust call, timed inside it: refreshing the QP's vectors from
  the state, then the warm-started dual active-set solve);
- DAQP through its C API, as an embedded user runs it (`benches/daqp_harness.c`, built
  against DAQP's C sources from its PyPI sdist, pinned by hash, with DAQP's own
  compiler flags, and again with `-march=native`, beside the embedded replay built with
  `-C target-cpu=native`): set up once, then per step the new
  linear term and bounds, `daqp_update_ldp` and a warm-started `daqp_solve`, timed in C;
  needs a C compiler (`cc`) and the sdist's download;
- DAQP through its Python API: `daqp.solve(H, f, A, bupper, blower)` per step (which
  builds and factorises each call), simple bounds passed as such, default tolerances;
- OSQP: set up once with the sparse `P` and `[I; A]`, then `update(q, l, u)` and a
  warm-started `solve()` per step, default settings (eps 1e-3), and again at 1e-8;
- ProxQP (proxsuite, dense): `init` once, `update(g, l, u, l_box, u_box)` and `solve()`
  per step, default settings (infinite bounds as ±1e20).

For each: the median and p99 of the time the solver reports for itself (for the two
compiled replays, each step's fastest of their interleaved passes) and the Python
call's median wall time, the steps it reported as not solved, and the largest
difference of its first move from the embedded solver's over the solved steps, as a
fraction of the input range. Times are one
run on a shared machine: compare ratios within one run.
"""

import argparse
import subprocess
import time

import numpy as np

import softctl

P_MAX = 137_895.0  # 20 psig, the Grub's valve range, Pa


def grub_mpc():
    grub = softctl.Grub(payload_kg=3 * softctl.KG_PER_LB)
    x_op = np.array([0.0, 0.0, 40_000.0, 40_000.0])
    u_op = np.array([40_000.0, 40_000.0])
    a_c, b_c, d_c = grub.linearize(x_op, u_op)
    a, b, d = softctl.zoh(a_c, b_c, d_c, 0.05)
    mpc = softctl.Mpc(
        a, b, q=100.0, r=1e-12, horizon=20, u_min=0.0, u_max=P_MAX, c=[0.0, 1.0, 0.0, 0.0],
        r_du=1e-9, du_max=8_000.0, control_horizon=8, y_min=-0.35, y_max=0.35,
        soft_linear=1e4, soft_quadratic=1.0, input_scale=[1000.0, 1000.0],
    )
    return grub, mpc, d


def closed_loop_qps(steps):
    """The QPs the embedded controller met along a closed loop on the truth plant."""
    grub, mpc, d = grub_mpc()
    x = np.array([0.0, 0.0, 40_000.0, 40_000.0])
    goals = [0.0, 0.3, -0.3, 0.5, -0.1]
    qps, moves, rust = [], [], []
    for k in range(steps):
        goal = goals[(k // 40) % len(goals)]
        u = mpc.solve(x, goal, d=d)
        rust.append(mpc.status["solve_time_s"])
        qps.append(mpc.qp())
        moves.append(u / 1000.0)  # solver units
        x = grub.step(x, u, 0.05)
    return qps, np.array(moves), np.array(rust)


def run_daqp(qps):
    import daqp

    moves, wall, own = [], [], []
    for qp in qps:
        n = len(qp["g"])
        bupper = np.concatenate([qp["ub"], qp["bu"]])
        blower = np.concatenate([qp["lb"], qp["bl"]])
        sense = np.zeros(len(bupper), dtype=np.intc)
        a = np.ascontiguousarray(qp["A"])
        t0 = time.perf_counter()
        x, _, flag, info = daqp.solve(qp["H"], qp["g"], a, bupper, blower, sense)
        wall.append(time.perf_counter() - t0)
        own.append(info.get("solve_time", np.nan) + info.get("setup_time", 0.0))
        moves.append(np.asarray(x)[:2] if flag == 1 else np.full(2, np.nan))
        assert len(x) == n
    return np.array(moves), np.array(wall), np.array(own)


# DAQP's C sources: its PyPI sdist, pinned by hash (the C API is not reachable from its
# Python package, which sets up and factorises on every call).
DAQP_SDIST = (
    "https://files.pythonhosted.org/packages/c2/5d/6ae925a74c02e68a1356a49261dc42af98fa1cda"
    "75c16428e49cb7b1f0f9/daqp-0.11.0.tar.gz"
)
DAQP_SHA256 = "2f27baf18d2acca14186498e651b34e0bed455627e777d3fd8ba655e7e40f920"
# The flags of DAQP's own Python build (its setup.py) without its timers (-DPROFILING),
# which would add two clock reads to every solve; and again for this machine's CPU.
DAQP_FLAGS = ["-O3", "-fassociative-math", "-fno-signed-zeros", "-fno-trapping-math"]


def daqp_harness(native):
    """benches/daqp_harness.c built against DAQP's C sources (cached under target/daqp)."""
    import hashlib
    import io
    import tarfile
    import urllib.request
    from pathlib import Path

    here = Path(__file__).resolve().parent
    root = here.parent / "target" / "daqp"
    src = root / "daqp-0.11.0" / "csrc"
    if not src.exists():
        data = urllib.request.urlopen(DAQP_SDIST, timeout=60).read()
        if hashlib.sha256(data).hexdigest() != DAQP_SHA256:
            raise RuntimeError("DAQP sdist: hash mismatch")
        root.mkdir(parents=True, exist_ok=True)
        with tarfile.open(fileobj=io.BytesIO(data)) as tar:
            tar.extractall(root, filter="data")
    flags = DAQP_FLAGS + (["-march=native"] if native else [])
    exe = root / ("daqp_harness_native" if native else "daqp_harness")
    sources = sorted(str(p) for p in (src / "src").glob("*.c"))
    subprocess.run(["cc", *flags, "-I", str(src / "include"), str(here / "daqp_harness.c"),
                    *sources, "-lm", "-o", str(exe)], check=True)
    return exe


# The compiled replays (the embedded solver's and DAQP's C API) run in ROUNDS
# interleaved rounds of PASSES passes over the recorded sequence, each pass from a fresh
# setup; each step's time is its fastest over all of them, so an interruption of the
# shared machine, or a slow spell during one solver's turn, counts for neither.
ROUNDS, PASSES = 5, 3


def compiled_replays(qps, commands):
    """Runs each `command QPS.bin PASSES` (the format of benches/daqp_harness.c) in
    interleaved rounds; per command, the first pass's first moves (NaN where not
    solved) and each step's fastest time."""
    import tempfile

    n, m = len(qps[0]["g"]), len(qps[0]["bl"])
    for qp in qps:  # the replays set up once: H and A must not change
        assert np.array_equal(qp["H"], qps[0]["H"]) and np.array_equal(qp["A"], qps[0]["A"])
    best, moves = {}, {}
    with tempfile.NamedTemporaryFile(suffix=".bin") as f:
        f.write(np.array([n, m, len(qps)], dtype="<i4").tobytes())
        f.write(np.ascontiguousarray(qps[0]["H"], dtype="<f8").tobytes())
        f.write(np.ascontiguousarray(qps[0]["A"], dtype="<f8").reshape(m, n).tobytes())
        for qp in qps:
            for key in ("g", "lb", "ub", "bl", "bu"):
                f.write(np.asarray(qp[key], dtype="<f8").tobytes())
        f.flush()
        for _ in range(ROUNDS):
            for name, command in commands:
                out = subprocess.run([*command, f.name, str(PASSES)], check=True,
                                     capture_output=True, text=True).stdout
                rows = [line.split() for line in out.splitlines()]
                assert len(rows) == PASSES * len(qps)
                ns = np.array([float(r[0]) for r in rows]).reshape(PASSES, len(qps)).min(axis=0)
                best[name] = np.minimum(best.get(name, ns), ns)
                moves[name] = np.array([[float(r[3]), float(r[4])] if int(r[1]) == 1 else [np.nan] * 2
                                        for r in rows[:len(qps)]])
    return {name: (moves[name], np.full(len(qps), np.nan), best[name] * 1e-9) for name, _ in commands}


def embedded_replay(native=False):
    """The `qp_replay` example, built in release (and again for this machine's CPU, in
    a target directory of its own)."""
    import os
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    env, target = dict(os.environ), root / "target"
    if native:
        env["RUSTFLAGS"] = env.get("RUSTFLAGS", "") + " -C target-cpu=native"
        target = target / "native"
        env["CARGO_TARGET_DIR"] = str(target)
    subprocess.run(["cargo", "build", "--quiet", "--release", "-p", "softctl-mpc", "--example", "qp_replay"],
                   cwd=root, check=True, env=env)
    return target / "release" / "examples" / "qp_replay"


def run_osqp(qps, eps=None):
    import osqp
    import scipy.sparse as sp

    first = qps[0]
    n = len(first["g"])
    stacked = lambda qp: sp.csc_matrix(np.vstack([np.eye(n), qp["A"]]))  # noqa: E731
    solver = osqp.OSQP()
    settings = dict(verbose=False, warm_starting=True)
    if eps is not None:
        settings.update(eps_abs=eps, eps_rel=eps, max_iter=100_000, polishing=True)
    solver.setup(P=sp.triu(sp.csc_matrix(first["H"])).tocsc(), q=first["g"], A=stacked(first),
                 l=np.concatenate([first["lb"], first["bl"]]), u=np.concatenate([first["ub"], first["bu"]]),
                 **settings)
    moves, wall, own = [], [], []
    for qp in qps:
        t0 = time.perf_counter()
        solver.update(q=qp["g"], l=np.concatenate([qp["lb"], qp["bl"]]), u=np.concatenate([qp["ub"], qp["bu"]]))
        r = solver.solve()
        wall.append(time.perf_counter() - t0)
        own.append(r.info.run_time)
        solved = r.info.status in ("solved", "solved inaccurate")
        moves.append(r.x[:2] if solved else np.full(2, np.nan))
    return np.array(moves), np.array(wall), np.array(own)


def run_proxqp(qps):
    import proxsuite

    # ProxQP takes no infinite bounds: ±1e20 stands for none (its documented practice).
    fin = lambda v: np.clip(v, -1e20, 1e20)  # noqa: E731
    first = qps[0]
    n, m = len(first["g"]), len(first["bl"])
    qp = proxsuite.proxqp.dense.QP(n, 0, m, box_constraints=True)
    qp.settings.compute_timings = True
    qp.init(first["H"], first["g"], None, None, first["A"], fin(first["bl"]), fin(first["bu"]),
            fin(first["lb"]), fin(first["ub"]))
    moves, wall, own = [], [], []
    for q in qps:
        t0 = time.perf_counter()
        qp.update(g=q["g"], l=fin(q["bl"]), u=fin(q["bu"]), l_box=fin(q["lb"]), u_box=fin(q["ub"]))
        qp.solve()
        wall.append(time.perf_counter() - t0)
        own.append(qp.results.info.run_time * 1e-6)  # reported in µs
        solved = str(qp.results.info.status).endswith("SOLVED")
        moves.append(np.array(qp.results.x[:2]) if solved else np.full(2, np.nan))
    return np.array(moves), np.array(wall), np.array(own)


def stats(v):
    v = np.asarray(v) * 1e6
    if not np.all(np.isfinite(v)):
        return "—", "—"
    return f"{np.median(v):.2f} µs", f"{np.percentile(v, 99):.2f} µs"


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=400)
    args = p.parse_args()
    qps, ref, rust = closed_loop_qps(args.steps)
    print(f"{len(qps)} closed-loop Grub QPs: {len(qps[0]['g'])} variables, {len(qps[0]['bl'])} general rows")
    print()
    print("| solver, as its users set it up | own time, median | p99 | Python call, median | failed | largest first-move difference from embedded (of range) |")
    print("|---|---|---|---|---|---|")
    med, p99 = stats(rust)
    print(f"| softctl embedded (`Mpc.solve`: QP refresh + warm solve) | {med} | {p99} | — | 0 | 0 |")
    compiled = [
        ("softctl embedded, the solve alone (`qp_replay`: bounds and linear term written, warm `ActiveSet::solve`)",
         embedded_replay),
        ("DAQP 0.11 C API: `daqp_update_ldp` + warm `daqp_solve` per step, defaults, DAQP's flags",
         lambda: daqp_harness(native=False)),
        ("softctl embedded, the solve alone, built with `-C target-cpu=native`",
         lambda: embedded_replay(native=True)),
        ("DAQP, the same, also `-march=native`", lambda: daqp_harness(native=True)),
    ]
    commands = []
    for name, build in compiled:
        try:
            commands.append((name, [str(build())]))
        except (OSError, RuntimeError, subprocess.CalledProcessError) as e:
            print(f"| {name} | not available ({e}) | | | |")
    results = compiled_replays(qps, commands) if commands else {}
    rows = [(name, lambda q, name=name: results[name]) for name, _ in commands]
    rows.append(("DAQP, `daqp.solve` per step (Python API: sets up every call), defaults", run_daqp))
    rows.append(("OSQP, `update` + warm `solve`, defaults (eps 1e-3)", lambda q: run_osqp(q)))
    rows.append(("OSQP, `update` + warm `solve`, eps 1e-8, polished", lambda q: run_osqp(q, 1e-8)))
    rows.append(("ProxQP dense, `update` + `solve`, defaults", run_proxqp))
    for name, fn in rows:
        try:
            moves, wall, own = fn(qps)
        except ImportError as e:
            print(f"| {name} | not installed ({e.name}) | | | |")
            continue
        ok = np.all(np.isfinite(moves), axis=1)
        dev = np.max(np.abs(moves[ok] - ref[ok])) / (P_MAX / 1000.0) if ok.any() else np.nan
        med, p99 = stats(own)
        print(f"| {name} | {med} | {p99} | {stats(wall)[0]} | {int((~ok).sum())} | {dev:.1e} |")


if __name__ == "__main__":
    main()
