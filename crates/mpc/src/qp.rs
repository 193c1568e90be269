//! The dense QP that one MPC step poses, the solver interface, and KKT residuals.
//!
//! ```text
//! minimise  ½ zᵀ H z + fᵀ z
//! subject to  lb ≤ z ≤ ub        (simple bounds, one per variable)
//!             bl ≤ A z ≤ bu      (general two-sided rows)
//! ```
//!
//! Only the leading `n ≤ NZ` variables and `m ≤ NM` rows are used; the rest of the
//! fixed-size storage is ignored. Bounds may be `±∞`. `H` and `A` change only at setup;
//! `f` and the bounds change every step.

use crate::error::{MpcError, SolveInfo};

/// A dense QP in fixed-size storage (row-major arrays).
///
/// Memory: `8·(NZ² + NM·NZ + 3·NZ + 2·NM) + 2·size_of::<usize>()` bytes.
#[derive(Clone, Debug, PartialEq)]
pub struct DenseQp<const NZ: usize, const NM: usize> {
    /// Number of variables in use.
    pub n: usize,
    /// Number of general rows in use.
    pub m: usize,
    /// Hessian (symmetric positive definite on the leading `n × n` block).
    pub h: [[f64; NZ]; NZ],
    /// General constraint rows.
    pub a: [[f64; NZ]; NM],
    /// Linear term.
    pub f: [f64; NZ],
    /// Lower simple bounds.
    pub lb: [f64; NZ],
    /// Upper simple bounds.
    pub ub: [f64; NZ],
    /// Lower bounds of the general rows.
    pub bl: [f64; NM],
    /// Upper bounds of the general rows.
    pub bu: [f64; NM],
}

impl<const NZ: usize, const NM: usize> DenseQp<NZ, NM> {
    /// An empty problem (`n = m = 0`, everything zero, bounds `±∞`).
    pub const fn new() -> Self {
        DenseQp {
            n: 0,
            m: 0,
            h: [[0.0; NZ]; NZ],
            a: [[0.0; NZ]; NM],
            f: [0.0; NZ],
            lb: [f64::NEG_INFINITY; NZ],
            ub: [f64::INFINITY; NZ],
            bl: [f64::NEG_INFINITY; NM],
            bu: [f64::INFINITY; NM],
        }
    }

    /// The objective `½ zᵀ H z + fᵀ z` at `z`.
    pub fn objective(&self, z: &[f64; NZ]) -> f64 {
        let mut v = 0.0;
        for i in 0..self.n {
            let hz: f64 = (0..self.n).map(|j| self.h[i][j] * z[j]).sum();
            v += z[i] * (0.5 * hz + self.f[i]);
        }
        v
    }

    /// KKT residuals of a primal–dual pair, each relative to the problem's scale.
    ///
    /// `y_bound[i]` and `y_row[r]` are the multipliers of the simple bound on `z_i` and
    /// of row `r`, positive when the upper side is active and negative when the lower
    /// side is, so that stationarity reads `H z + f + y_bound + Aᵀ y_row = 0`.
    pub fn kkt_residuals(
        &self,
        z: &[f64; NZ],
        y_bound: &[f64; NZ],
        y_row: &[f64; NM],
    ) -> KktResiduals {
        let (n, m) = (self.n, self.m);
        let mut az = [0.0; NM];
        for r in 0..m {
            az[r] = (0..n).map(|j| self.a[r][j] * z[j]).sum();
        }
        // Stationarity, relative to the largest term it sums.
        let mut stat: f64 = 0.0;
        let mut scale: f64 = 1.0;
        for i in 0..n {
            let hz: f64 = (0..n).map(|j| self.h[i][j] * z[j]).sum();
            let aty: f64 = (0..m).map(|r| self.a[r][i] * y_row[r]).sum();
            stat = stat.max((hz + self.f[i] + y_bound[i] + aty).abs());
            scale = scale
                .max(hz.abs())
                .max(self.f[i].abs())
                .max(y_bound[i].abs())
                .max(aty.abs());
        }
        // Primal violation and complementarity, relative to 1 + |bound|.
        let mut primal: f64 = 0.0;
        let mut dual: f64 = 0.0;
        let mut compl: f64 = 0.0;
        let mut check = |val: f64, lo: f64, hi: f64, y: f64| {
            let rel = |b: f64| 1.0 + if b.is_finite() { b.abs() } else { 0.0 };
            primal = primal.max((lo - val) / rel(lo)).max((val - hi) / rel(hi));
            if y > 0.0 {
                if hi.is_finite() {
                    compl = compl.max(y * (hi - val).abs() / rel(hi));
                } else {
                    dual = dual.max(y);
                }
            } else if y < 0.0 {
                if lo.is_finite() {
                    compl = compl.max(-y * (val - lo).abs() / rel(lo));
                } else {
                    dual = dual.max(-y);
                }
            }
        };
        for i in 0..n {
            check(z[i], self.lb[i], self.ub[i], y_bound[i]);
        }
        for r in 0..m {
            check(az[r], self.bl[r], self.bu[r], y_row[r]);
        }
        KktResiduals {
            stationarity: stat / scale,
            primal,
            dual,
            complementarity: compl,
        }
    }
}

impl<const NZ: usize, const NM: usize> Default for DenseQp<NZ, NM> {
    fn default() -> Self {
        Self::new()
    }
}

/// Scaled KKT residuals (see [`DenseQp::kkt_residuals`]).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct KktResiduals {
    /// `‖H z + f + y_bound + Aᵀ y_row‖∞ / max(1, largest term)`.
    pub stationarity: f64,
    /// Largest bound violation, each relative to `1 + |bound|`.
    pub primal: f64,
    /// Largest multiplier on a side whose bound is infinite (wrong sign).
    pub dual: f64,
    /// Largest `|y| · distance to its bound`, relative to `1 + |bound|`.
    pub complementarity: f64,
}

impl KktResiduals {
    /// The largest of the four residuals.
    pub fn max(&self) -> f64 {
        self.stationarity
            .max(self.primal)
            .max(self.dual)
            .max(self.complementarity)
    }
}

/// A solver for [`DenseQp`]: the embedded [`crate::ActiveSet`] or, with feature
/// `clarabel`, `clarabel_backend::ClarabelQp`.
pub trait QpSolver<const NZ: usize, const NM: usize> {
    /// Takes `H` and `A` (and the sizes `n`, `m`); called once, and again whenever
    /// they change. The only place a solver may factorise.
    fn setup(&mut self, qp: &DenseQp<NZ, NM>) -> Result<(), MpcError>;
    /// Solves with `qp`'s current `f` and bounds, using the `H` and `A` given to the
    /// last [`QpSolver::setup`].
    fn solve(&mut self, qp: &DenseQp<NZ, NM>) -> SolveInfo;
    /// The last solution (leading `n` entries meaningful).
    fn solution(&self) -> &[f64; NZ];
}
