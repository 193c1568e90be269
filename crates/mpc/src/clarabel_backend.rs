//! The Clarabel backend (feature `clarabel`): the same [`DenseQp`] solved by the
//! Clarabel interior-point solver.
//!
//! The QP becomes Clarabel's `min ½ zᵀPz + qᵀz, A z + s = b, s ≥ 0` with one
//! non-negative row per finite bound (`z_i ≤ ub`, `−z_i ≤ −lb`, `a_r z ≤ bu`,
//! `−a_r z ≤ −bl`). `P` (upper triangle of `H`) and the general rows keep a dense
//! pattern, explicit zeros included, so the solver is built once and every later
//! change is an in-place update: `update_q` / `update_b` each step, `update_P` /
//! `update_A` after [`QpSolver::setup`]. In-place updates need `presolve_enable =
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

/// A [`QpSolver`] backed by Clarabel (see the module docs).
pub struct ClarabelQp<const NZ: usize, const NM: usize> {
    settings: DefaultSettings<f64>,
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

    /// A backend with the given Clarabel settings. For in-place updates they must have
    /// `presolve_enable` and `input_sparse_dropzeros` off.
    pub fn with_settings(settings: DefaultSettings<f64>) -> Self {
        ClarabelQp {
            settings,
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

    /// Values of `P` (upper triangle, column by column) and of `A` in the order of
    /// [`ClarabelQp::build`]'s pattern.
    fn fill_values(&mut self, qp: &DenseQp<NZ, NM>) {
        let n = qp.n;
        self.p_nz.clear();
        for j in 0..n {
            for i in 0..=j {
                self.p_nz.push(qp.h[i][j]);
            }
        }
        self.a_nz.clear();
        for j in 0..n {
            for &(general, idx, upper) in &self.rows {
                let sign = if upper { 1.0 } else { -1.0 };
                if general {
                    self.a_nz.push(sign * qp.a[idx][j]);
                } else if idx == j {
                    self.a_nz.push(sign);
                }
            }
        }
    }

    fn build(&mut self, qp: &DenseQp<NZ, NM>) -> Result<(), MpcError> {
        let n = qp.n;
        core::mem::swap(&mut self.rows, &mut self.rows_now);
        self.fill_values(qp);
        let mut colptr = Vec::with_capacity(n + 1);
        let mut rowval = Vec::new();
        colptr.push(0);
        for j in 0..n {
            for i in 0..=j {
                rowval.push(i);
            }
            colptr.push(rowval.len());
        }
        let p = CscMatrix::new(n, n, colptr, rowval, self.p_nz.clone());
        let mrows = self.rows.len();
        let mut colptr = Vec::with_capacity(n + 1);
        let mut rowval = Vec::new();
        colptr.push(0);
        for j in 0..n {
            for (row, &(general, idx, _)) in self.rows.iter().enumerate() {
                if general || idx == j {
                    rowval.push(row);
                }
            }
            colptr.push(rowval.len());
        }
        let a = CscMatrix::new(mrows, n, colptr, rowval, self.a_nz.clone());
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
        if self.solver.is_none() || self.rows != self.rows_now {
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
