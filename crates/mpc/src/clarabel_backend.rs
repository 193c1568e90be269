//! The Clarabel backend (feature `clarabel`): the same [`DenseQp`] solved by the
//! Clarabel interior-point solver.
//!
//! The QP becomes Clarabel's `min ½ zᵀPz + qᵀz, A z + s = b, s ≥ 0` with one
//! non-negative row per finite bound (`z_i ≤ ub`, `−z_i ≤ −lb`, `a_r z ≤ bu`,
//! `−a_r z ≤ −bl`). [`ClarabelQp::new`] keeps a dense pattern of `P` (upper triangle
//! of `H`) and the general rows, explicit zeros included, so the solver is built once
//! and every later change is an in-place update: `update_q` / `update_b` each step,
//! `update_P` / `update_A` after [`QpSolver::setup`].
//! [`ClarabelQp::with_clarabel_defaults`] stores only the true nonzeros and keeps
//! Clarabel's default tolerances: the setup a Clarabel user would choose, for speed
//! comparisons. In-place updates need `presolve_enable =
//! false` and `input_sparse_dropzeros = false` (Clarabel refuses them otherwise);
//! [`ClarabelQp::default_settings`] sets both and tightens the tolerances to 1e-10 so
//! it can serve as the reference for the embedded solver. The solver is rebuilt only
//! if the set of finite bounds changes.
//!
//! This backend allocates (at build time, and inside Clarabel's solve); it is for
//! desktop use and testing, not for the control loop on a microcontroller.

use crate::error::{MpcError, SolveInfo, SolveStatus};
use crate::qp::{DenseQp, QpSolver};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT,
    SolverStatus,
};
use std::vec::Vec;

/// Where one Clarabel row comes from: `(general?, index, upper side?)`.
type RowSource = (bool, usize, bool);

/// Stored matrix entries, `(row, column)`, column by column.
type Pattern = Vec<(usize, usize)>;

/// A [`QpSolver`] backed by Clarabel (see the module docs).
pub struct ClarabelQp<const NZ: usize, const NM: usize> {
    settings: DefaultSettings<f64>,
    /// Store only the nonzeros of `P` and `A` (else every entry, explicit zeros kept).
    sparse: bool,
    /// The stored entries: `P`'s `(row, column)` (upper triangle) and `A`'s `(Clarabel
    /// row, column)`, column by column.
    p_pattern: Pattern,
    a_pattern: Pattern,
    solver: Option<DefaultSolver<f64>>,
    rows: Vec<RowSource>,
    rows_now: Vec<RowSource>,
    matrices_changed: bool,
    p_nz: Vec<f64>,
    a_nz: Vec<f64>,
    q: Vec<f64>,
    b: Vec<f64>,
    n: usize,
    m: usize,
    z: [f64; NZ],
    y_s: [f64; NZ],
    y_g: [f64; NM],
}

impl<const NZ: usize, const NM: usize> ClarabelQp<NZ, NM> {
    /// Clarabel settings for in-place updates and reference accuracy: presolve off,
    /// structural zeros kept, quiet, gap and feasibility tolerances 1e-10.
    pub fn default_settings() -> DefaultSettings<f64> {
        DefaultSettingsBuilder::default()
            .presolve_enable(false)
            .input_sparse_dropzeros(false)
            .verbose(false)
            .tol_gap_abs(1e-11)
            .tol_gap_rel(1e-11)
            .tol_feas(1e-11)
            .tol_ktratio(1e-10)
            .reduced_tol_gap_abs(1e-9)
            .reduced_tol_gap_rel(1e-9)
            .reduced_tol_feas(1e-9)
            .reduced_tol_ktratio(1e-8)
            .max_iter(500)
            .build()
            .expect("valid Clarabel settings")
    }

    /// A backend with [`ClarabelQp::default_settings`].
    pub fn new() -> Self {
        Self::with_settings(Self::default_settings())
    }

    /// Clarabel as its own users would set it up for this QP: only the true nonzeros of
    /// `P` and `A` stored (a pattern change rebuilds the solver), Clarabel's default
    /// tolerances; presolve off and zeros kept only because in-place updates need them.
    /// The fair baseline for speed.
    pub fn with_clarabel_defaults() -> Self {
        let settings = DefaultSettingsBuilder::default()
            .presolve_enable(false)
            .input_sparse_dropzeros(false)
            .verbose(false)
            .build()
            .expect("valid Clarabel settings");
        ClarabelQp {
            sparse: true,
            ..Self::with_settings(settings)
        }
    }

    /// A backend with the given Clarabel settings. For in-place updates they must have
    /// `presolve_enable` and `input_sparse_dropzeros` off.
    pub fn with_settings(settings: DefaultSettings<f64>) -> Self {
        ClarabelQp {
            settings,
            sparse: false,
            p_pattern: Vec::new(),
            a_pattern: Vec::new(),
            solver: None,
            rows: Vec::new(),
            rows_now: Vec::new(),
            matrices_changed: true,
            p_nz: Vec::new(),
            a_nz: Vec::new(),
            q: Vec::new(),
            b: Vec::new(),
            n: 0,
            m: 0,
            z: [0.0; NZ],
            y_s: [0.0; NZ],
            y_g: [0.0; NM],
        }
    }

    /// Multipliers of the simple bounds (positive: upper side active).
    pub fn bound_multipliers(&self) -> &[f64; NZ] {
        &self.y_s
    }

    /// Multipliers of the general rows (positive: upper side active).
    pub fn row_multipliers(&self) -> &[f64; NM] {
        &self.y_g
    }

    /// `true` once a Clarabel solver has been built (it is then updated in place).
    pub fn is_built(&self) -> bool {
        self.solver.is_some()
    }

    fn finite_rows(&mut self, qp: &DenseQp<NZ, NM>) {
        self.rows_now.clear();
        for i in 0..qp.n {
            if qp.ub[i].is_finite() {
                self.rows_now.push((false, i, true));
            }
            if qp.lb[i].is_finite() {
                self.rows_now.push((false, i, false));
            }
        }
        for r in 0..qp.m {
            if qp.bu[r].is_finite() {
                self.rows_now.push((true, r, true));
            }
            if qp.bl[r].is_finite() {
                self.rows_now.push((true, r, false));
            }
        }
    }

    /// The entries to store, column by column: every entry of `P`'s upper triangle and
    /// of `A`'s rows (dense), or only the nonzero ones (sparse).
    fn patterns(&self, qp: &DenseQp<NZ, NM>) -> (Pattern, Pattern) {
        let n = qp.n;
        let keep = |v: f64| !self.sparse || v != 0.0;
        let mut p = Vec::new();
        let mut a = Vec::new();
        for j in 0..n {
            for i in 0..=j {
                if keep(qp.h[i][j]) {
                    p.push((i, j));
                }
            }
            for (row, &(general, idx, _)) in self.rows_now.iter().enumerate() {
                let stored = if general {
                    keep(qp.a[idx][j])
                } else {
                    idx == j
                };
                if stored {
                    a.push((row, j));
                }
            }
        }
        (p, a)
    }

    /// Values of `P` and `A` at the stored pattern's entries, in its order.
    fn fill_values(&mut self, qp: &DenseQp<NZ, NM>) {
        self.p_nz.clear();
        for &(i, j) in &self.p_pattern {
            self.p_nz.push(qp.h[i][j]);
        }
        self.a_nz.clear();
        for &(row, j) in &self.a_pattern {
            let (general, idx, upper) = self.rows[row];
            let sign = if upper { 1.0 } else { -1.0 };
            self.a_nz
                .push(if general { sign * qp.a[idx][j] } else { sign });
        }
    }

    /// A CSC matrix of `pattern` (column by column) with `values`.
    fn csc(rows: usize, cols: usize, pattern: &[(usize, usize)], values: &[f64]) -> CscMatrix<f64> {
        let mut colptr = Vec::with_capacity(cols + 1);
        let mut rowval = Vec::with_capacity(pattern.len());
        colptr.push(0);
        let mut k = 0;
        for j in 0..cols {
            while k < pattern.len() && pattern[k].1 == j {
                rowval.push(pattern[k].0);
                k += 1;
            }
            colptr.push(rowval.len());
        }
        CscMatrix::new(rows, cols, colptr, rowval, values.to_vec())
    }

    fn build(&mut self, qp: &DenseQp<NZ, NM>) -> Result<(), MpcError> {
        let n = qp.n;
        (self.p_pattern, self.a_pattern) = self.patterns(qp);
        core::mem::swap(&mut self.rows, &mut self.rows_now);
        self.fill_values(qp);
        let p = Self::csc(n, n, &self.p_pattern, &self.p_nz);
        let mrows = self.rows.len();
        let a = Self::csc(mrows, n, &self.a_pattern, &self.a_nz);
        self.vectors(qp);
        let cones = [NonnegativeConeT(mrows)];
        let solver = DefaultSolver::new(&p, &self.q, &a, &self.b, &cones, self.settings.clone())
            .map_err(|_| MpcError::Backend("Clarabel refused the problem"))?;
        self.solver = Some(solver);
        self.matrices_changed = false;
        Ok(())
    }

    fn vectors(&mut self, qp: &DenseQp<NZ, NM>) {
        self.q.clear();
        self.q.extend_from_slice(&qp.f[..qp.n]);
        self.b.clear();
        for &(general, idx, upper) in &self.rows {
            self.b.push(match (general, upper) {
                (false, true) => qp.ub[idx],
                (false, false) => -qp.lb[idx],
                (true, true) => qp.bu[idx],
                (true, false) => -qp.bl[idx],
            });
        }
    }

    fn solve_inner(&mut self, qp: &DenseQp<NZ, NM>) -> Result<SolveInfo, MpcError> {
        self.finite_rows(qp);
        // New matrices with another sparsity pattern cannot be updated in place.
        let repattern = self.sparse && self.matrices_changed && {
            let (p, a) = self.patterns(qp);
            p != self.p_pattern || a != self.a_pattern
        };
        if self.solver.is_none() || self.rows != self.rows_now || repattern {
            self.build(qp)?;
        } else {
            if self.matrices_changed {
                self.fill_values(qp);
                let solver = self.solver.as_mut().expect("built");
                solver
                    .update_P(&self.p_nz)
                    .and_then(|_| solver.update_A(&self.a_nz))
                    .map_err(|_| MpcError::Backend("Clarabel refused a matrix update"))?;
                self.matrices_changed = false;
            }
            self.vectors(qp);
            let solver = self.solver.as_mut().expect("built");
            solver
                .update_q(&self.q)
                .and_then(|_| solver.update_b(&self.b))
                .map_err(|_| MpcError::Backend("Clarabel refused a vector update"))?;
        }
        let solver = self.solver.as_mut().expect("built");
        solver.solve();
        let sol = &solver.solution;
        let status = match sol.status {
            // AlmostSolved: within the reduced tolerances, set to 1e-9 here.
            SolverStatus::Solved | SolverStatus::AlmostSolved => SolveStatus::Optimal,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                SolveStatus::Infeasible
            }
            SolverStatus::MaxIterations | SolverStatus::MaxTime => SolveStatus::IterationLimit,
            _ => SolveStatus::BackendFailure,
        };
        self.z = [0.0; NZ];
        self.z[..qp.n].copy_from_slice(&sol.x[..qp.n]);
        self.y_s = [0.0; NZ];
        self.y_g = [0.0; NM];
        for (k, &(general, idx, upper)) in self.rows.iter().enumerate() {
            let y = if upper { sol.z[k] } else { -sol.z[k] };
            if general {
                self.y_g[idx] += y;
            } else {
                self.y_s[idx] += y;
            }
        }
        Ok(SolveInfo {
            status,
            iterations: sol.iterations,
        })
    }
}

impl<const NZ: usize, const NM: usize> Default for ClarabelQp<NZ, NM> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const NZ: usize, const NM: usize> QpSolver<NZ, NM> for ClarabelQp<NZ, NM> {
    fn setup(&mut self, qp: &DenseQp<NZ, NM>) -> Result<(), MpcError> {
        if qp.n > NZ || qp.m > NM {
            return Err(MpcError::Backend("problem larger than its storage"));
        }
        if qp.n != self.n || qp.m != self.m {
            self.solver = None;
        }
        self.n = qp.n;
        self.m = qp.m;
        self.matrices_changed = true;
        Ok(())
    }

    fn solve(&mut self, qp: &DenseQp<NZ, NM>) -> SolveInfo {
        match self.solve_inner(qp) {
            Ok(info) => info,
            Err(_) => {
                self.solver = None;
                SolveInfo {
                    status: SolveStatus::BackendFailure,
                    iterations: 0,
                }
            }
        }
    }

    fn solution(&self) -> &[f64; NZ] {
        &self.z
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::active_set::tests::random_qp;
    use crate::active_set::ActiveSet;
    use crate::testutil::Rng;

    #[test]
    fn agrees_with_the_embedded_solver_on_random_qps_and_updates_in_place() {
        let mut rng = Rng(3);
        let mut c = ClarabelQp::<8, 10>::new();
        let mut e = ActiveSet::<8, 10>::default();
        let mut qp = random_qp::<8, 10>(&mut rng, 8, 10);
        c.setup(&qp).unwrap();
        e.setup(&qp).unwrap();
        for trial in 0..40 {
            // New linear term and bounds each time, same matrices and finiteness.
            for i in 0..8 {
                qp.f[i] = rng.uniform(-3.0, 3.0);
            }
            let ic = c.solve(&qp);
            let ie = e.solve(&qp);
            assert_eq!(ic.status, SolveStatus::Optimal, "trial {trial}");
            assert_eq!(ie.status, SolveStatus::Optimal, "trial {trial}");
            for i in 0..8 {
                assert!(
                    (c.solution()[i] - e.solution()[i]).abs() < 1e-7,
                    "trial {trial}"
                );
            }
            let r = qp.kkt_residuals(c.solution(), c.bound_multipliers(), c.row_multipliers());
            assert!(r.max() < 1e-7, "{r:?}");
        }
        assert!(c.is_built());
    }

    #[test]
    fn the_sparse_default_tolerance_setup_agrees_and_rebuilds_on_a_new_pattern() {
        let mut rng = Rng(5);
        let mut qp = random_qp::<8, 10>(&mut rng, 8, 10);
        // Structural zeros, as a condensed MPC's rows have; each row's bounds then
        // recentred on a point inside the box, so the problem stays feasible.
        let recentre = |qp: &mut DenseQp<8, 10>| {
            let mid: [f64; 8] = core::array::from_fn(|j| {
                let (lo, hi) = (qp.lb[j], qp.ub[j]);
                match (lo.is_finite(), hi.is_finite()) {
                    (true, true) => 0.5 * (lo + hi),
                    (true, false) => lo,
                    (false, true) => hi,
                    _ => 0.0,
                }
            });
            for r in 0..10 {
                let v: f64 = (0..8).map(|j| qp.a[r][j] * mid[j]).sum();
                if qp.bl[r].is_finite() {
                    qp.bl[r] = v - 1.0;
                }
                if qp.bu[r].is_finite() {
                    qp.bu[r] = v + 1.0;
                }
            }
        };
        for r in 0..10 {
            for j in 0..8 {
                if (r + j) % 3 == 0 {
                    qp.a[r][j] = 0.0;
                }
            }
        }
        recentre(&mut qp);
        let mut c = ClarabelQp::<8, 10>::with_clarabel_defaults();
        let mut e = ActiveSet::<8, 10>::default();
        for round in 0..2 {
            if round == 1 {
                // A zero becomes a nonzero: another pattern, so the solver is rebuilt.
                qp.a[0][0] = 0.7;
                recentre(&mut qp);
            }
            c.setup(&qp).unwrap();
            e.setup(&qp).unwrap();
            for trial in 0..20 {
                for i in 0..8 {
                    qp.f[i] = rng.uniform(-3.0, 3.0);
                }
                assert_eq!(c.solve(&qp).status, SolveStatus::Optimal);
                assert_eq!(e.solve(&qp).status, SolveStatus::Optimal);
                for i in 0..8 {
                    let d = (c.solution()[i] - e.solution()[i]).abs();
                    // Clarabel's default tolerances (1e-8 relative gap).
                    assert!(d < 1e-5, "round {round} trial {trial}: {d}");
                }
            }
            let stored = c.a_pattern.len();
            let general: usize = c.rows.iter().filter(|r| r.0).count();
            // Stored entries: the bound rows' single 1s plus the rows' nonzeros only.
            assert!(stored < c.rows.len() - general + general * 8, "{stored}");
        }
    }

    use crate::coupling_torque::{joint_model, joint_output, tests as ct};
    use crate::mpc::{Mpc, Preview};
    use crate::problem::{Limits, LinearModel, Scaling, Weights};
    use crate::settings::MpcSettings;
    use crate::testutil::{grub_problem, kpa, P_MAX};
    use nalgebra::{SMatrix, SVector, Vector1, Vector2};
    use softctl_plant::{king_louie::KingLouie, pam_linear::PamLinear, zoh};

    /// One random problem: model, initial state, previous input, setpoints, drift.
    type Trial<const NX: usize, const NU: usize, const NY: usize, const N: usize> = (
        LinearModel<NX, NU, NY>,
        SVector<f64, NX>,
        SVector<f64, NU>,
        [SVector<f64, NY>; N],
        SVector<f64, NX>,
    );

    /// Embedded and Clarabel on random problems of one shape until 1000 have been
    /// compared: first moves agree to 1e-6 of the input range, the embedded solution
    /// meets the KKT conditions to 1e-8 on every problem, and constraints are active in
    /// most. Clarabel may stop short of its 1e-11 tolerances (insufficient progress)
    /// on at most 1 % of the problems; those are left out of the comparison only.
    fn agree<
        const NX: usize,
        const NU: usize,
        const NY: usize,
        const N: usize,
        const NZ: usize,
        const NM: usize,
    >(
        name: &str,
        weights: &Weights<NU, NY>,
        limits: &Limits<NU, NY>,
        scaling: &Scaling<NU, NY>,
        mut sample: impl FnMut(&mut Rng) -> Trial<NX, NU, NY, N>,
    ) {
        const TRIALS: usize = 1000;
        let mut rng = Rng(0x5eed ^ NX as u64 ^ (N as u64) << 8);
        let settings = MpcSettings::default();
        let first = sample(&mut rng).0;
        let mut emb =
            Mpc::<NX, NU, NY, N, NZ, NM>::new(&first, weights, limits, scaling, &settings).unwrap();
        let mut cla = Mpc::<NX, NU, NY, N, NZ, NM, ClarabelQp<NZ, NM>>::with_solver(
            &first,
            weights,
            limits,
            scaling,
            &settings,
            ClarabelQp::new(),
        )
        .unwrap();
        let range = limits.u_max - limits.u_min;
        let (mut worst, mut active, mut worst_kkt) = (0.0f64, 0, 0.0f64);
        let (mut compared, mut skipped, mut t) = (0, 0, 0);
        while compared < TRIALS {
            t += 1;
            let (model, x0, up, s, d) = sample(&mut rng);
            emb.set_model(&model).unwrap();
            cla.set_model(&model).unwrap();
            let a = emb.step(&x0, &up, Preview::Sequence(&s), Preview::Held(d));
            let b = cla.step(&x0, &up, Preview::Sequence(&s), Preview::Held(d));
            assert!(
                a.info.status.is_optimal(),
                "{name} trial {t}: embedded {:?}",
                a.info
            );
            let r = emb.qp().kkt_residuals(
                emb.solver().solution(),
                emb.solver().bound_multipliers(),
                emb.solver().row_multipliers(),
            );
            worst_kkt = worst_kkt.max(r.max());
            active += (emb.solver().active_count() > 0) as usize;
            if !b.info.status.is_optimal() {
                skipped += 1;
                assert!(
                    skipped * 100 <= TRIALS,
                    "{name}: Clarabel failed {skipped} times"
                );
                continue;
            }
            compared += 1;
            worst = worst.max((a.u - b.u).component_div(&range).amax());
        }
        std::eprintln!("{name}: max |u_emb − u_clar| / range = {worst:.2e}, KKT ≤ {worst_kkt:.1e}, active in {active}/{t}, Clarabel short of tolerance in {skipped}");
        assert!(worst <= 1e-6, "{name}: {worst:e}");
        assert!(worst_kkt <= 1e-8, "{name}: KKT {worst_kkt:e}");
        assert!(
            active >= TRIALS / 2,
            "{name}: constraints active in only {active} trials"
        );
    }

    #[test]
    fn grub_shape_agrees_with_clarabel() {
        let (model, weights, mut limits, _) = grub_problem(10_000.0);
        limits.y_min = Vector1::new(-1.0);
        limits.y_max = Vector1::new(1.0);
        agree::<4, 2, 1, 20, 41, 78>("Grub", &weights, &limits, &kpa(), |rng| {
            let x0 = SVector::<f64, 4>::new(
                rng.uniform(-1.0, 1.0),
                rng.uniform(-0.8, 0.8),
                rng.uniform(0.0, P_MAX),
                rng.uniform(0.0, P_MAX),
            );
            let up = Vector2::new(rng.uniform(0.0, P_MAX), rng.uniform(0.0, P_MAX));
            let (base, slope) = (rng.uniform(-1.2, 1.2), rng.uniform(-0.05, 0.05));
            let s = core::array::from_fn(|k| Vector1::new(base + slope * k as f64));
            let d = SVector::<f64, 4>::new(rng.uniform(-0.3, 0.3), 0.0, 0.0, 0.0);
            (model, x0, up, s, d)
        });
    }

    #[test]
    fn ankle_shape_agrees_with_clarabel() {
        let dis = zoh(&PamLinear::SINGLE.state_space(), 0.1);
        let model = LinearModel::from_discrete(&dis, SMatrix::<f64, 1, 2>::new(1.0, 0.0));
        let weights = Weights::diagonal(Vector1::new(1.0), Vector1::new(0.0), Vector1::new(20.0));
        let limits = Limits {
            u_min: Vector1::new(0.0),
            u_max: Vector1::new(10.0),
            du_max: Vector1::new(1.0),
            y_min: Vector1::new(0.0),
            y_max: Vector1::new(10.0),
            ..Limits::default()
        };
        agree::<2, 1, 1, 10, 11, 29>("ankle", &weights, &limits, &Scaling::default(), |rng| {
            let x0 = SVector::<f64, 2>::new(rng.uniform(0.0, 10.0), rng.uniform(-2.0, 2.0));
            let up = Vector1::new(rng.uniform(0.0, 10.0));
            let (amp, ph, off) = (
                rng.uniform(0.0, 8.0),
                rng.uniform(0.0, 6.3),
                rng.uniform(2.0, 8.0),
            );
            let s =
                core::array::from_fn(|k| Vector1::new(off + amp * libm::sin(ph + 0.3 * k as f64)));
            (model, x0, up, s, SVector::zeros())
        });
    }

    #[test]
    fn king_louie_joint_shape_agrees_with_clarabel() {
        let arm = KingLouie::default();
        agree::<4, 2, 1, 10, 21, 38>(
            "King Louie joint",
            &ct::joint_weights(),
            &ct::joint_limits(),
            &kpa(),
            |rng| {
                let q = core::array::from_fn(|_| rng.uniform(-1.0, 1.0));
                let qd = core::array::from_fn(|_| rng.uniform(-1.0, 1.0));
                let x = ct::arm_state(q, qd, rng.uniform(0.0, P_MAX));
                let j = 1 + (rng.next_u64() % 3) as usize;
                let dis = zoh(&joint_model(&arm.paper_form(&x), &x, j), 0.05);
                let model = LinearModel::from_discrete(&dis, joint_output());
                let x0 = SVector::<f64, 4>::new(
                    qd[j],
                    q[j],
                    rng.uniform(0.0, P_MAX),
                    rng.uniform(0.0, P_MAX),
                );
                let up = Vector2::new(rng.uniform(0.0, P_MAX), rng.uniform(0.0, P_MAX));
                let target = rng.uniform(-1.5, 1.5);
                (model, x0, up, [Vector1::new(target); 10], dis.d)
            },
        );
    }

    #[test]
    fn tinympc_shape_agrees_with_clarabel() {
        let mut rng = Rng(11);
        let a = SMatrix::<f64, 10, 10>::from_fn(|i, j| {
            (i == j) as u8 as f64 + rng.uniform(-0.05, 0.05)
        });
        let b = SMatrix::<f64, 10, 4>::from_fn(|_, _| rng.uniform(-0.1, 0.1));
        let model = LinearModel {
            a,
            b,
            c: SMatrix::identity(),
        };
        let weights =
            Weights::diagonal(SVector::repeat(1.0), SVector::repeat(0.1), SVector::zeros());
        let limits = Limits::input_box(SVector::repeat(-3.0), SVector::repeat(3.0));
        agree::<10, 4, 10, 10, 40, 0>(
            "TinyMPC size",
            &weights,
            &limits,
            &Scaling::default(),
            |rng| {
                let x0 = SVector::<f64, 10>::from_fn(|_, _| rng.uniform(-5.0, 5.0));
                let up = SVector::<f64, 4>::from_fn(|_, _| rng.uniform(-3.0, 3.0));
                (model, x0, up, [SVector::zeros(); 10], SVector::zeros())
            },
        );
    }
}
