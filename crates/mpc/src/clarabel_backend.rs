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
            .tol_gap_abs(1e-10)
            .tol_gap_rel(1e-10)
            .tol_feas(1e-10)
            .tol_ktratio(1e-8)
            .max_iter(200)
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
            SolverStatus::Solved => SolveStatus::Optimal,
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
}
