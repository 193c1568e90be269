//! Replays a sequence of QPs through the embedded solver as an MPC step would: set up
//! once (`H`, `A`), then per step write the new linear term and bounds into the
//! [`DenseQp`] and solve, warm-started from the previous working set. Each step's
//! solve is timed here, so the figure is the solver's own (`benches/qp_solvers.py` runs
//! it beside DAQP's C API on the same file).
//!
//! `cargo run --release -p softctl-mpc --example qp_replay -- QPS.bin [PASSES]`
//!
//! Input (little-endian): `i32` n, m (general rows), steps; `H` (n·n, row-major) and
//! `A` (m·n, row-major) as `f64`; then per step `f`, `lb`, `ub` (n each) and `bl`, `bu`
//! (m each). `PASSES` (default 1): passes over the whole sequence, each with a fresh
//! solver. Output, one line per step and pass: nanoseconds, 1 if optimal (else 0),
//! iterations, `z₀`, `z₁`.

use softctl_mpc::{ActiveSet, DenseQp, QpSolver, SolveStatus};
use std::io::Write;
use std::time::Instant;

/// The file's numbers, read in order.
struct Reader {
    bytes: Vec<u8>,
    at: usize,
}

impl Reader {
    fn take<const K: usize>(&mut self) -> Result<[u8; K], String> {
        let chunk = self
            .bytes
            .get(self.at..self.at + K)
            .ok_or_else(|| format!("input ends at byte {}", self.at))?;
        self.at += K;
        Ok(chunk.try_into().expect("K bytes"))
    }
    fn count(&mut self) -> Result<usize, String> {
        let v = i32::from_le_bytes(self.take()?);
        usize::try_from(v).map_err(|_| format!("negative size {v}"))
    }
    fn value(&mut self) -> Result<f64, String> {
        Ok(f64::from_le_bytes(self.take()?))
    }
    fn fill(&mut self, out: &mut [f64]) -> Result<(), String> {
        out.iter_mut().try_for_each(|x| {
            *x = self.value()?;
            Ok(())
        })
    }
}

/// Replays every step `passes` times in a solver of capacity `NZ × NM`.
fn replay<const NZ: usize, const NM: usize>(
    r: &mut Reader,
    n: usize,
    m: usize,
    steps: usize,
    passes: usize,
) -> Result<(), String> {
    let mut qp = Box::new(DenseQp::<NZ, NM>::new());
    qp.n = n;
    qp.m = m;
    for i in 0..n {
        r.fill(&mut qp.h[i][..n])?;
    }
    for g in 0..m {
        r.fill(&mut qp.a[g][..n])?;
    }
    let start = r.at;
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    for _ in 0..passes {
        r.at = start;
        let mut solver = Box::new(ActiveSet::<NZ, NM>::default());
        replay_pass(r, &mut qp, &mut solver, steps, &mut out)?;
    }
    Ok(())
}

/// One pass: set up on the first step's data, then every step's solve.
fn replay_pass<const NZ: usize, const NM: usize>(
    r: &mut Reader,
    qp: &mut DenseQp<NZ, NM>,
    solver: &mut ActiveSet<NZ, NM>,
    steps: usize,
    out: &mut impl Write,
) -> Result<(), String> {
    let (n, m) = (qp.n, qp.m);
    let start = r.at;
    for k in 0..steps {
        r.fill(&mut qp.f[..n])?;
        r.fill(&mut qp.lb[..n])?;
        r.fill(&mut qp.ub[..n])?;
        r.fill(&mut qp.bl[..m])?;
        r.fill(&mut qp.bu[..m])?;
        if k == 0 {
            solver.setup(qp).map_err(|e| format!("setup: {e}"))?;
        }
        let t0 = Instant::now();
        let info = solver.solve(qp);
        let ns = t0.elapsed().as_nanos();
        let z = solver.solution();
        let ok = u8::from(info.status == SolveStatus::Optimal);
        writeln!(out, "{ns} {ok} {} {:e} {:e}", info.iterations, z[0], z[1])
            .map_err(|e| e.to_string())?;
    }
    debug_assert_eq!(r.at - start, steps * 8 * (3 * n + 2 * m));
    Ok(())
}

fn main() {
    let run = || -> Result<(), String> {
        let path = std::env::args().nth(1).ok_or("usage: qp_replay QPS.bin")?;
        let bytes = std::fs::read(&path).map_err(|e| format!("{path}: {e}"))?;
        let mut r = Reader { bytes, at: 0 };
        let passes = match std::env::args().nth(2) {
            None => 1,
            Some(p) => p
                .parse()
                .map_err(|_| format!("passes: {p:?} is not a count"))?,
        };
        let (n, m, steps) = (r.count()?, r.count()?, r.count()?);
        // The smallest of a few capacities that holds the problem (rows are stored
        // at the capacity's stride, as in the shipped shapes).
        match (n, m) {
            (..=24, ..=64) => replay::<24, 64>(&mut r, n, m, steps, passes),
            (..=48, ..=128) => replay::<48, 128>(&mut r, n, m, steps, passes),
            _ => Err(format!("{n} variables and {m} rows: over 48 × 128")),
        }
    };
    if let Err(e) = run() {
        eprintln!("qp_replay: {e}");
        std::process::exit(2);
    }
}
