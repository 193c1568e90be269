//! The embedded QP solver: a dual active-set method on the least-distance form of the
//! QP, in fixed-size storage (no heap, `no_std`).
//!
//! # Method
//! The approach is DAQP's (Arnström, Bemporad & Axehill, IEEE TAC 2022). At setup,
//! `H = Rᵀ R` (Cholesky, once) and the QP of [`DenseQp`] becomes the least-distance
//! problem
//!
//! ```text
//! minimise ½‖w‖²   subject to   lo ≤ M w ≤ hi,     z = R⁻¹ (w − v),   v = R⁻ᵀ f,
//! ```
//!
//! whose rows are the rows of `R⁻¹` (simple bounds) and of `A R⁻¹` (general rows),
//! each normalised to unit length. A step changes only `f` and the bounds, hence only
//! `v`, `lo`, `hi`: nothing is refactorised.
//!
//! The dual of the least-distance problem is solved by a primal active-set method on
//! the multipliers `λ`. For a working set `W` the constrained stationary point solves
//! `M_W M_Wᵀ λ* = −d_W` with the factor `M_W M_Wᵀ = L D Lᵀ`, which is updated, not
//! recomputed, when a row enters (one forward substitution) or leaves (a rank-one
//! update of the trailing block). If `λ*` has a wrong-signed entry the method steps
//! from `λ` towards `λ*` until the first entry reaches zero and drops that row;
//! otherwise `w = −M_Wᵀ λ*` and the most violated row joins `W`. A row that is
//! linearly dependent on `W` (zero pivot) triggers DAQP's singular step along the
//! null direction of `M_Wᵀ`. The loop ends when `λ*` has the right signs and `w`
//! satisfies every row: the KKT conditions then hold to `primal_tol` / `dual_tol`.
//!
//! The objective is scaled so that `max diag H = 1` and rows are unit-length, so the
//! tolerances are distances in the decision variables' own units.
//!
//! # In the QP's own variables
//! The method never forms `M`, `w` or `v`. With `z_u = −H⁻¹ f` (the unconstrained
//! minimiser) and, for each row `a` of the working set, its direction
//! `p = (s·H)⁻¹ aᵀ / ‖a R⁻¹‖`:
//!
//! ```text
//! z = R⁻¹ (w − v) = z_u − Σ_W λ_i p_i,     (M Mᵀ)_ij = a_i·p_j / ‖a_i R⁻¹‖,
//! d_i = (b_i − a_i·z_u) / ‖a_i R⁻¹‖,       m_g·w − hi_g = (a_g·z − bu_g) / ‖a_g R⁻¹‖,
//! ```
//!
//! so the Gram entries are sparse dot products (a simple bound's is one entry of
//! `p`), the bounds are needed for the working set's rows only, and every other row
//! is tested in the QP's units, `lb ≤ z ≤ ub` and `bl ≤ A z ≤ bu` with `A` sparse
//! (rate rows have two entries), at the cost of `A z` rather than `M w`; only a
//! violated row is normalised. A simple bound's direction is a row of `(s·H)⁻¹`
//! scaled; a general row's is stored.
//!
//! # Lazy rows
//! Setup computes only the Cholesky factor `Lc = Rᵀ` of `s·H`. Rows of `(s·H)⁻¹`
//! (a forward and a back substitution each) and general rows' directions are built
//! the first time they are needed after a setup, and most are never needed: a row is
//! built when it is first violated. Until every row of `(s·H)⁻¹` is built, products
//! with it are the two triangular solves with `Lc`; from the second solve after a
//! setup on, all of them are, and the products are one dot product per entry. When
//! the model changes on every step (Coupling-Torque MPC), this removes most of the
//! setup; when it does not (the Grub), every solve runs on the dense inverse.
//!
//! # Warm start
//! `W` and its factor survive from one solve to the next (the factor depends only on
//! which rows are in `W`, not on the bounds). Each solve restarts from `λ = 0` on the
//! old `W`, which is always dual feasible: rows whose `λ*` has the wrong sign are
//! dropped at no cost, and a good guess finishes in one or two iterations. After
//! [`QpSolver::setup`] with new matrices the old `W` is refactorised row by row.
//!
//! # Why not ADMM (TinyMPC) or an interior-point method here
//! ADMM stops at a tolerance on a fixed-point residual, so active constraints hold only
//! approximately; an interior-point method cannot be warm-started and its cost does
//! not drop when the active set is unchanged. A dual active-set method ends on an
//! exact vertex of the active set, warm-starts naturally from the previous control
//! step, and handles simple bounds at half the cost of general rows.

use crate::error::{MpcError, SolveInfo, SolveStatus};
use crate::qp::{DenseQp, QpSolver};
use crate::settings::ActiveSetSettings;

/// Marks a row not yet built since the last setup (in place of its norm).
const UNBUILT: f64 = -1.0;

/// The embedded dual active-set solver for [`DenseQp<NZ, NM>`](DenseQp).
///
/// Memory: exactly [`ActiveSet::MEMORY_BYTES`] bytes, all inline (no heap). The
/// figures for the shipped configurations are in [`crate::shapes`].
#[derive(Clone, Debug)]
pub struct ActiveSet<const NZ: usize, const NM: usize> {
    settings: ActiveSetSettings,
    n: usize,
    m: usize,
    /// Objective scale `s = 1 / max diag H`.
    obj_scale: f64,
    /// Until every column of `(s·H)⁻¹` is built (`phase ≤ LAZY_SOLVES`): in the
    /// strictly lower triangle the Cholesky factor `Lc = Rᵀ` of `s·H` (row-major), in
    /// the upper triangle with the diagonal `(s·H)⁻¹` (symmetric), filled a column at a
    /// time, each column when first needed after a setup (building column `i` writes
    /// entries `(i, j ≥ i)` and `(j < i, i)`). From then on (`phase > LAZY_SOLVES`),
    /// all of `(s·H)⁻¹`, mirrored into the lower triangle; `Lc` is not needed again
    /// before the next setup.
    lc: [[f64; NZ]; NZ],
    /// Reciprocals of the diagonal of `Lc`: the triangular solves multiply by them,
    /// so a division (several times a multiplication's latency) is not on each
    /// solve's chain of dependent entries.
    ld_inv: [f64; NZ],
    /// Reciprocal norms of the simple rows of the least-distance problem,
    /// `1 / ‖e_iᵀ R⁻¹‖ = 1 / √(s·H)⁻¹_ii` (`UNBUILT`: column `i` of `(s·H)⁻¹` not built
    /// since the setup). Every use of a norm divides by it: stored as the reciprocal,
    /// the iterations multiply.
    rn_inv: [f64; NZ],
    /// Per general row `g`: `p_g = (s·H)⁻¹ a_gᵀ / ‖a_g R⁻¹‖`, the change of `z` per
    /// unit of its multiplier (built when first needed after a setup).
    pg: [[f64; NZ]; NM],
    /// Reciprocal norms `1 / ‖a_g R⁻¹‖` of the general rows (0 marks an all-zero row,
    /// which is skipped; `UNBUILT` a row not built since the setup).
    mn_inv: [f64; NM],
    /// The unconstrained minimiser `−H⁻¹ f`.
    zu: [f64; NZ],
    /// Working set: constraint ids (`< NZ` simple bound, `≥ NZ` general row `id − NZ`).
    ws: [usize; NZ],
    /// Per working-set slot: the upper side is active.
    upper: [bool; NZ],
    /// Per working-set slot: the least-distance bound of its active side.
    bnd: [f64; NZ],
    n_active: usize,
    /// Membership flags, simple rows.
    in_ws_s: [bool; NZ],
    /// Membership flags, general rows.
    in_ws_g: [bool; NM],
    /// Solves since the last setup, capped at `LAZY_SOLVES + 1`; from then on all of
    /// `(s·H)⁻¹` is stored and products with it are one dot product per entry
    /// (independent, SIMD-friendly) instead of two triangular solves with `Lc`.
    phase: u8,
    /// Unit lower-triangular factor of `M_W M_Wᵀ` (row-major, strictly lower part used).
    l: [[f64; NZ]; NZ],
    /// Diagonal of the factor.
    dg: [f64; NZ],
    lam: [f64; NZ],
    lam_star: [f64; NZ],
    /// Forward-substitution values, valid for slots `< reuse`.
    fwd: [f64; NZ],
    reuse: usize,
    /// Factor row of a constraint about to enter the working set.
    srow: [f64; NZ],
    /// Primal solution.
    z: [f64; NZ],
    /// Multipliers of the simple bounds and of the general rows (QP convention).
    y_s: [f64; NZ],
    y_g: [f64; NM],
    /// Scratch for the setup-time refactorisation.
    scratch_ids: [usize; NZ],
    /// Support of each general row of `A`: `[lo, gap_lo, gap_hi, hi]`, its nonzeros
    /// lie in `lo..gap_lo` and `gap_hi..hi` (the longest interior run of zeros cut
    /// out), so that `A z` costs the number of nonzeros, not `m · n`.
    support: [[usize; 4]; NM],
    /// Row `g` has row `g − 1`'s support and the same numbers on it but in its last
    /// column: an output's upper and lower soft bound, one prediction with the
    /// slack's sign apart. Testing the rows then forms that prediction once for both.
    twin: [bool; NM],
    /// Some general row is all zeros (`mn_inv` 0).
    zero_rows: bool,
}

impl<const NZ: usize, const NM: usize> ActiveSet<NZ, NM> {
    /// `core::mem::size_of::<ActiveSet<NZ, NM>>()`, spelled out (checked by a test):
    /// `8·(2·NZ² + NM·NZ + 11·NZ + 2·NM + 1)` bytes of floats (the Cholesky factor
    /// with `(s·H)⁻¹`, the general rows' directions, the working-set factor and the
    /// vectors), `(2·NZ + 4·NM + 4)` words of indices, the 40-byte settings and
    /// `2·NZ + 2·NM + 1` flag bytes, rounded up to 8.
    pub const MEMORY_BYTES: usize = {
        let floats = 2 * NZ * NZ + NM * NZ + 11 * NZ + 2 * NM + 1;
        let words = 2 * NZ + 4 * NM + 4;
        let settings = 40;
        let flags = 2 * NZ + 2 * NM + 2;
        let raw = floats * 8 + words * core::mem::size_of::<usize>() + settings + flags;
        raw.div_ceil(8) * 8
    };

    /// A solver with the given settings; call [`QpSolver::setup`] before solving.
    pub const fn new(settings: ActiveSetSettings) -> Self {
        ActiveSet {
            settings,
            n: 0,
            m: 0,
            obj_scale: 1.0,
            lc: [[0.0; NZ]; NZ],
            ld_inv: [0.0; NZ],
            rn_inv: [0.0; NZ],
            pg: [[0.0; NZ]; NM],
            mn_inv: [0.0; NM],
            zu: [0.0; NZ],
            ws: [0; NZ],
            upper: [false; NZ],
            bnd: [0.0; NZ],
            n_active: 0,
            in_ws_s: [false; NZ],
            in_ws_g: [false; NM],
            phase: 0,
            l: [[0.0; NZ]; NZ],
            dg: [0.0; NZ],
            lam: [0.0; NZ],
            lam_star: [0.0; NZ],
            fwd: [0.0; NZ],
            reuse: 0,
            srow: [0.0; NZ],
            z: [0.0; NZ],
            y_s: [0.0; NZ],
            y_g: [0.0; NM],
            scratch_ids: [0; NZ],
            support: [[0; 4]; NM],
            twin: [false; NM],
            zero_rows: false,
        }
    }

    /// The settings in force.
    pub fn settings(&self) -> &ActiveSetSettings {
        &self.settings
    }

    /// Replaces the settings (validated).
    pub fn set_settings(&mut self, settings: ActiveSetSettings) -> Result<(), MpcError> {
        settings.validate()?;
        self.settings = settings;
        Ok(())
    }

    /// Forgets the working set: the next solve starts cold.
    pub fn reset(&mut self) {
        while self.n_active > 0 {
            self.clear_slot_flag(self.n_active - 1);
            self.n_active -= 1;
        }
        self.reuse = 0;
    }

    /// Number of constraints in the working set after the last solve.
    pub fn active_count(&self) -> usize {
        self.n_active
    }

    /// Multipliers of the simple bounds after the last optimal solve (positive: upper
    /// bound active, negative: lower bound active).
    pub fn bound_multipliers(&self) -> &[f64; NZ] {
        &self.y_s
    }

    /// Multipliers of the general rows after the last optimal solve (same signs).
    pub fn row_multipliers(&self) -> &[f64; NM] {
        &self.y_g
    }

    // --- rows and their directions ----------------------------------------------

    /// `A_g x` for general row `g` of `a` (the `A` given to the last setup), over its
    /// support only: [`Self::a_head`] plus the last nonzero column's product.
    #[inline(never)]
    fn a_dot(&self, a: &[[f64; NZ]; NM], g: usize, x: &[f64; NZ]) -> f64 {
        if self.support[g][3] == 0 {
            return 0.0;
        }
        self.a_dot_from_head(a, g, x, self.a_head(a, g, x))
    }

    /// `A_g x` from its [`Self::a_head`]: the last nonzero column's product added.
    #[inline]
    fn a_dot_from_head(&self, a: &[[f64; NZ]; NM], g: usize, x: &[f64; NZ], head: f64) -> f64 {
        let last = self.support[g][3] - 1;
        head + a[g][last] * x[last]
    }

    /// `A_g x` over row `g`'s support without its last nonzero column (`hi − 1`), the
    /// part a twin row shares (see `twin`). A non-empty row only. Inlined: testing the
    /// rows calls it once per row, and the call cost more than a short row's products.
    #[inline(always)]
    fn a_head(&self, a: &[[f64; NZ]; NM], g: usize, x: &[f64; NZ]) -> f64 {
        let [lo, glo, ghi, hi] = self.support[g];
        let (a, last) = (&a[g], hi - 1);
        if ghi < hi {
            dot(&a[lo..glo], &x[lo..glo]) + dot(&a[ghi..last], &x[ghi..last])
        } else {
            // No interior gap: the last column ends the one segment.
            dot(&a[lo..last], &x[lo..last])
        }
    }

    /// `x ← (s·H)⁻¹ x`: with all of `(s·H)⁻¹` stored, one dot product per entry
    /// (independent of one another); otherwise a forward and a back substitution with
    /// `Lc` (each entry waits for the one before).
    fn hinv_solve(&self, x: &mut [f64; NZ]) {
        let n = self.n;
        if self.phase > LAZY_SOLVES {
            let t = *x;
            for i in 0..n {
                x[i] = dot(&self.lc[i][..n], &t[..n]);
            }
        } else {
            lc_solve(&self.lc, &self.ld_inv, &mut x[..n]);
            lct_solve(&self.lc, &self.ld_inv, &mut x[..n]);
        }
    }

    /// Builds column `i` of `(s·H)⁻¹` (`Lc y = e_i` from entry `i` on, then `Lcᵀ x = y`)
    /// and the reciprocal norm of simple row `i`, `rn_inv[i] = 1 / ‖y‖`.
    fn build_hinv_column(&mut self, i: usize) {
        let n = self.n;
        let mut y = [0.0; NZ];
        y[i] = self.ld_inv[i];
        let mut ss = y[i] * y[i];
        for j in i + 1..n {
            y[j] = -dot(&self.lc[j][i..j], &y[i..j]) * self.ld_inv[j];
            ss += y[j] * y[j];
        }
        lct_solve(&self.lc, &self.ld_inv, &mut y[..n]);
        for j in 0..i {
            self.lc[j][i] = y[j];
        }
        self.lc[i][i..n].copy_from_slice(&y[i..n]);
        self.rn_inv[i] = 1.0 / libm::sqrt(ss);
    }

    /// Builds every column of `(s·H)⁻¹` not built yet and mirrors the upper triangle
    /// into the lower one, over `Lc` (the switch to `phase > LAZY_SOLVES`).
    fn complete_hinv(&mut self) {
        let n = self.n;
        for i in 0..n {
            self.ensure_simple(i);
        }
        for i in 0..n {
            for j in 0..i {
                self.lc[i][j] = self.lc[j][i];
            }
        }
    }

    /// Builds column `i` of `(s·H)⁻¹` unless it was built since the last setup.
    #[inline]
    fn ensure_simple(&mut self, i: usize) {
        if self.rn_inv[i] == UNBUILT {
            self.build_hinv_column(i);
        }
    }

    /// Builds general row `g`'s direction `p_g` and reciprocal norm `mn_inv[g]`, and
    /// returns the norm (`qp.a` is the `A` given to the last setup): `‖a R⁻¹‖ =
    /// ‖Lc⁻¹ aᵀ‖` by forward substitution from the row's first nonzero on, then
    /// `p_g = Lc⁻ᵀ (Lc⁻¹ aᵀ) / ‖a R⁻¹‖`; with all of `(s·H)⁻¹` stored, `p` is the sum of
    /// its rows over the row's support and `‖a R⁻¹‖² = a·p`.
    fn build_row(&mut self, qp: &DenseQp<NZ, NM>, g: usize) -> f64 {
        let n = self.n;
        let [lo, glo, ghi, hi] = self.support[g];
        let a = &qp.a[g];
        let mut p = [0.0; NZ];
        let nrm = if self.phase > LAZY_SOLVES {
            for i in (lo..glo).chain(ghi..hi) {
                if a[i] != 0.0 {
                    axpy(a[i], &self.lc[i][..n], &mut p[..n]);
                }
            }
            libm::sqrt(libm::fmax(self.a_dot(&qp.a, g, &p), 0.0))
        } else {
            p[lo..hi].copy_from_slice(&a[lo..hi]);
            for j in lo..n {
                let (head, tail) = p.split_at_mut(j);
                tail[0] = (tail[0] - dot(&self.lc[j][lo..j], &head[lo..j])) * self.ld_inv[j];
            }
            let nrm = libm::sqrt(dot(&p[lo..n], &p[lo..n]));
            lct_solve(&self.lc, &self.ld_inv, &mut p[..n]);
            nrm
        };
        let inv = if nrm > 0.0 { 1.0 / nrm } else { 0.0 };
        for (x, v) in self.pg[g][..n].iter_mut().zip(&p[..n]) {
            *x = v * inv;
        }
        self.mn_inv[g] = inv;
        nrm
    }

    /// Builds general row `g` unless it was built since the last setup.
    #[inline]
    fn ensure_row(&mut self, qp: &DenseQp<NZ, NM>, g: usize) {
        if self.mn_inv[g] == UNBUILT {
            self.build_row(qp, g);
        }
    }

    /// `x ← x + alpha · p_c` for the direction `p_c` of row `c` (built): `z` moves by
    /// `−λ_c p_c` per multiplier `λ_c` of the normalised row. A simple bound's is
    /// column `c` of `(s·H)⁻¹` over `‖e_cᵀ R⁻¹‖`.
    #[inline]
    fn axpy_direction(&self, c: usize, alpha: f64, x: &mut [f64; NZ]) {
        let n = self.n;
        if c < NZ {
            let a = alpha * self.rn_inv[c];
            if self.phase > LAZY_SOLVES {
                axpy(a, &self.lc[c][..n], &mut x[..n]);
            } else {
                for j in 0..c {
                    x[j] += a * self.lc[j][c];
                }
                axpy(a, &self.lc[c][c..n], &mut x[c..n]);
            }
        } else {
            axpy(alpha, &self.pg[c - NZ][..n], &mut x[..n]);
        }
    }

    /// `a_c·x` for row `c`: `x_c` for a simple bound, `A_g x` for general row `g`.
    #[inline]
    fn row_value(&self, qp: &DenseQp<NZ, NM>, c: usize, x: &[f64; NZ]) -> f64 {
        if c < NZ {
            x[c]
        } else {
            self.a_dot(&qp.a, c - NZ, x)
        }
    }

    /// The QP's bound of row `c` on the given side.
    #[inline]
    fn row_bound(qp: &DenseQp<NZ, NM>, c: usize, upper: bool) -> f64 {
        match (c < NZ, upper) {
            (true, true) => qp.ub[c],
            (true, false) => qp.lb[c],
            (false, true) => qp.bu[c - NZ],
            (false, false) => qp.bl[c - NZ],
        }
    }

    /// `1 / ‖a_c R⁻¹‖`, the reciprocal norm of row `c` (built) in the least-distance
    /// problem.
    #[inline]
    fn row_norm_inv(&self, c: usize) -> f64 {
        if c < NZ {
            self.rn_inv[c]
        } else {
            self.mn_inv[c - NZ]
        }
    }

    /// Entry `m_a·m_b` of `M Mᵀ` for built rows `a` and `b`: `a`'s normalised row
    /// applied to `b`'s direction (`m_a·m_b = a_a (s·H)⁻¹ a_bᵀ / (‖·‖ ‖·‖)`), with the
    /// sparser row (a simple bound) applied.
    #[inline]
    fn rows_dot(&self, qp: &DenseQp<NZ, NM>, a: usize, b: usize) -> f64 {
        let (a, b) = if b < NZ && a >= NZ { (b, a) } else { (a, b) };
        match (a < NZ, b < NZ) {
            (true, true) => self.lc[a.min(b)][a.max(b)] * (self.rn_inv[a] * self.rn_inv[b]),
            (true, false) => self.pg[b - NZ][a] * self.rn_inv[a],
            _ => self.row_value(qp, a, &self.pg[b - NZ]) * self.row_norm_inv(a),
        }
    }

    /// The least-distance bound of row `c` (built) on the given side: a QP bound `b`
    /// on `a·z` becomes `m·w ≤ (b − a·z_u) / ‖a R⁻¹‖` for the normalised row `m` and
    /// the unconstrained minimiser `z_u` (the same for `≥`).
    #[inline]
    fn ldp_bound(&self, qp: &DenseQp<NZ, NM>, c: usize, upper: bool) -> f64 {
        (Self::row_bound(qp, c, upper) - self.row_value(qp, c, &self.zu)) * self.row_norm_inv(c)
    }

    fn set_flag(&mut self, c: usize, on: bool) {
        if c < NZ {
            self.in_ws_s[c] = on;
        } else {
            self.in_ws_g[c - NZ] = on;
        }
    }

    fn clear_slot_flag(&mut self, slot: usize) {
        let c = self.ws[slot];
        self.set_flag(c, false);
    }

    // --- working-set factor -----------------------------------------------------

    /// Fills `srow` with the factor row of constraint `c` against the working set and
    /// returns its pivot (≈ 0 when `c` is linearly dependent on the working set).
    fn factor_row(&mut self, qp: &DenseQp<NZ, NM>, c: usize) -> f64 {
        let k = self.n_active;
        // Gram entries with the rows already in W, then forward substitution with
        // `sd = D srow` kept alongside, so that each step is one dot product.
        let mut sd = [0.0; NZ];
        for i in 0..k {
            let y = self.rows_dot(qp, self.ws[i], c) - dot(&self.l[i][..i], &sd[..i]);
            self.srow[i] = y / self.dg[i];
            sd[i] = y;
        }
        self.rows_dot(qp, c, c) - dot(&self.srow[..k], &sd[..k])
    }

    /// Appends constraint `c` with multiplier `lam` if it is linearly independent of the
    /// working set; `false` (nothing changed) otherwise.
    fn try_append(&mut self, qp: &DenseQp<NZ, NM>, c: usize, upper: bool, lam: f64) -> bool {
        let k = self.n_active;
        let dnew = self.factor_row(qp, c);
        if k >= self.n || dnew.is_nan() || dnew < self.settings.singular_tol {
            return false;
        }
        self.l[k][..k].copy_from_slice(&self.srow[..k]);
        self.ws[k] = c;
        self.upper[k] = upper;
        self.lam[k] = lam;
        self.dg[k] = dnew;
        self.n_active = k + 1;
        self.set_flag(c, true);
        true
    }

    /// Adds violated constraint `c` to the working set. When it is linearly dependent
    /// on the working set, takes DAQP's singular step first: moves `λ` along the null
    /// direction `p` of `[M_W; m_c]ᵀ` (oriented to increase the dual objective) until a
    /// multiplier reaches zero, drops that row, and tries again. `false` when nothing
    /// blocks the singular step: the constraints are inconsistent.
    fn add(&mut self, qp: &DenseQp<NZ, NM>, c: usize, upper: bool) -> bool {
        let mut lam_c = 0.0;
        loop {
            if self.try_append(qp, c, upper, lam_c) {
                self.bnd[self.n_active - 1] = self.ldp_bound(qp, c, upper);
                return true;
            }
            // srow holds c's factor row; p = −L⁻ᵀ srow on W, 1 on c, times the side.
            let k = self.n_active;
            let side = if upper { 1.0 } else { -1.0 };
            for i in 0..k {
                self.lam_star[i] = -self.srow[i];
            }
            back_substitute(&self.l, &mut self.lam_star[..k]);
            let mut best = f64::INFINITY;
            let mut r = usize::MAX;
            for i in 0..k {
                let p = side * self.lam_star[i];
                if self.wrong_sign(i, p) {
                    let a = -self.lam[i] / p;
                    if a < best {
                        best = a;
                        r = i;
                    }
                }
            }
            if r == usize::MAX {
                return false;
            }
            for i in 0..k {
                self.lam[i] += best * side * self.lam_star[i];
            }
            lam_c += best * side;
            self.remove(r);
        }
    }

    /// Removes working-set slot `r`: a rank-one update of the factor's trailing block.
    fn remove(&mut self, r: usize) {
        let k = self.n_active;
        self.clear_slot_flag(r);
        // w = column r of L below the diagonal; alpha = D_r.
        let mut alpha = self.dg[r];
        let mut wv = [0.0; NZ];
        for i in r + 1..k {
            wv[i - r - 1] = self.l[i][r];
        }
        // Shift rows up and drop column r.
        for i in r..k - 1 {
            for j in 0..r {
                self.l[i][j] = self.l[i + 1][j];
            }
            for j in r..i {
                self.l[i][j] = self.l[i + 1][j + 1];
            }
            self.dg[i] = self.dg[i + 1];
            self.ws[i] = self.ws[i + 1];
            self.upper[i] = self.upper[i + 1];
            self.bnd[i] = self.bnd[i + 1];
            self.lam[i] = self.lam[i + 1];
        }
        let t_len = k - 1 - r;
        // L₂₂ D₂ L₂₂ᵀ + alpha w wᵀ (Gill, Golub, Murray & Saunders, method C1).
        for t in 0..t_len {
            let p = wv[t];
            let row = r + t;
            let dn = self.dg[row] + alpha * p * p;
            let beta = p * alpha / dn;
            alpha = self.dg[row] * alpha / dn;
            self.dg[row] = dn;
            for s in t + 1..t_len {
                wv[s] -= p * self.l[r + s][row];
                self.l[r + s][row] += beta * wv[s];
            }
        }
        self.n_active = k - 1;
        if r < self.reuse {
            self.reuse = r;
        }
    }

    /// `λ*` for the current working set (forward substitutions reused where valid).
    fn compute_csp(&mut self) {
        let k = self.n_active;
        for i in self.reuse..k {
            self.fwd[i] = -self.bnd[i] - dot(&self.l[i][..i], &self.fwd[..i]);
        }
        self.reuse = k;
        for i in 0..k {
            self.lam_star[i] = self.fwd[i] / self.dg[i];
        }
        back_substitute(&self.l, &mut self.lam_star[..k]);
    }

    #[inline]
    fn wrong_sign(&self, i: usize, x: f64) -> bool {
        let tol = self.settings.dual_tol;
        if self.upper[i] {
            x < -tol
        } else {
            x > tol
        }
    }

    /// Regular case: step towards `λ*` and drop the first blocking row. `false` when
    /// `λ*` is dual feasible.
    fn remove_blocking(&mut self) -> bool {
        let mut best = f64::INFINITY;
        let mut r = usize::MAX;
        for i in 0..self.n_active {
            if self.wrong_sign(i, self.lam_star[i]) {
                let a = self.lam[i] / (self.lam[i] - self.lam_star[i]);
                if a < best {
                    best = a;
                    r = i;
                }
            }
        }
        if r == usize::MAX {
            return false;
        }
        for i in 0..self.n_active {
            self.lam[i] += best * (self.lam_star[i] - self.lam[i]);
        }
        self.remove(r);
        true
    }

    /// `z = z_u − Σ_W λ_i p_i`: the primal point of the multipliers `λ` (in the
    /// least-distance problem, `z = R⁻¹ (w − v)` with `w = −M_Wᵀ λ`).
    fn primal_solution(&mut self) {
        let mut z = self.zu;
        for i in 0..self.n_active {
            self.axpy_direction(self.ws[i], -self.lam[i], &mut z);
        }
        self.z = z;
    }

    /// The most violated row not in `W`, by more than `primal_tol`, at the primal point
    /// of the current `λ` (left in `z`).
    ///
    /// The rows are tested in the QP's own units, `lb ≤ z ≤ ub` and `bl ≤ A z ≤ bu`
    /// with `A` sparse (rate rows have two entries), and only a violated row is
    /// normalised: its violation in the least-distance problem is the QP's divided by
    /// the row's norm (`m·w − hi = (a·z − b) / ‖a R⁻¹‖`), so it is the same test as
    /// `M w ≤ hi` at the cost of `A z` instead of `M w`. A row is built the first time
    /// it is violated after a setup; rows that stay satisfied never are.
    fn most_violated(&mut self, qp: &DenseQp<NZ, NM>) -> Option<(usize, bool)> {
        self.primal_solution();
        let mut worst = self.settings.primal_tol;
        let mut pick = None;
        for i in 0..self.n {
            let Some((excess, up)) = excess(self.z[i], qp.lb[i], qp.ub[i]) else {
                continue;
            };
            if self.in_ws_s[i] {
                continue;
            }
            self.ensure_simple(i);
            let viol = excess * self.rn_inv[i];
            if viol > worst {
                worst = viol;
                pick = Some((i, up));
            }
        }
        // The last row's `a_head`: a twin row reads its predecessor's (a twin and the
        // row before it are never all-zero rows, which are skipped).
        let mut head = 0.0;
        for g in 0..self.m {
            if self.zero_rows && self.mn_inv[g] == 0.0 {
                continue;
            }
            if !self.twin[g] {
                head = self.a_head(&qp.a, g, &self.z);
            }
            let az = self.a_dot_from_head(&qp.a, g, &self.z, head);
            let Some((excess, up)) = excess(az, qp.bl[g], qp.bu[g]) else {
                continue;
            };
            if self.in_ws_g[g] {
                continue;
            }
            self.ensure_row(qp, g);
            if self.mn_inv[g] == 0.0 {
                continue;
            }
            let viol = excess * self.mn_inv[g];
            if viol > worst {
                worst = viol;
                pick = Some((g + NZ, up));
            }
        }
        pick
    }

    /// One step of iterative refinement of `(z, λ)` on the final working set, with
    /// residuals taken in the QP's own variables: `z = z_u − Σ λ_i p_i` loses digits
    /// to cancellation when `f` is large next to `H` (a stiff soft-constraint penalty),
    /// and this restores them at the cost of about one iteration. Uses the existing
    /// factors only.
    ///
    /// The active simple bounds are first set exactly, and the step is taken only
    /// where the cancellation shows: when an active general row misses its KKT
    /// conditions by more than `refine_tol`, in the measure of
    /// [`DenseQp::kkt_residuals`] (its primal residual `|b − a·z|` and its
    /// complementarity residual `|y| |b − a·z|`, relative to `1 + |b|`). Those
    /// residuals are the step's first part, so the test costs `k` sparse products.
    /// Where it passes, the step would move the point by its rounding: on the Grub's
    /// closed-loop QPs the active rows hold to 3e-12 and stationarity to 4e-14
    /// (relative) before it, and on random QPs up to `κ(H)` = 1e10 with linear terms
    /// up to 1e7 the KKT residuals with and without the test agree within a factor of
    /// two or stay under `refine_tol` (tested). (The stationarity residual is that of
    /// the inverse of `H`, which a step in the same precision hardly improves.)
    ///
    /// Out of line: it runs once a solve, and inlined into the solve it made the
    /// firmware images larger (the CARR's past its flash budget).
    #[inline(never)]
    fn refine(&mut self, qp: &DenseQp<NZ, NM>) {
        let (n, k, s) = (self.n, self.n_active, self.obj_scale);
        let tol = self.settings.refine_tol;
        // The simple bounds first, so that the rows' residuals below see them exact.
        for i in 0..k {
            let c = self.ws[i];
            if c < NZ {
                self.z[c] = Self::row_bound(qp, c, self.upper[i]);
            }
        }
        // The active general rows' residuals `(b − a·z) / ‖row‖` on the active side,
        // tested as `|b − a·z|` against the QP's multiplier `|y| = |λ| / (‖row‖ s)`.
        let mut res = [0.0; NZ];
        let mut accurate = tol > 0.0;
        for i in 0..k {
            let c = self.ws[i];
            if c < NZ {
                continue;
            }
            let b = Self::row_bound(qp, c, self.upper[i]);
            let inv = self.row_norm_inv(c);
            let gap = b - self.row_value(qp, c, &self.z);
            res[i] = gap * inv;
            let y = (self.lam[i] * inv / s).abs();
            accurate &= gap.abs() * y.max(1.0) <= tol * (1.0 + b.abs());
        }
        if accurate {
            return;
        }
        // r = s(H z + f) + Σ μ a, with μ = λ / ‖row‖; q = (s·H)⁻¹ r.
        let mut q = [0.0; NZ];
        for i in 0..n {
            q[i] = s * (dot(&qp.h[i][..n], &self.z[..n]) + qp.f[i]);
        }
        for i in 0..k {
            let c = self.ws[i];
            let mu = self.lam[i] * self.row_norm_inv(c);
            if c < NZ {
                q[c] += mu;
            } else {
                axpy(mu, &qp.a[c - NZ][..n], &mut q[..n]);
            }
        }
        self.hinv_solve(&mut q);
        // K δλ = −(b − a·z + a·q) / ‖row‖ on the active side.
        for i in 0..k {
            let c = self.ws[i];
            let aq = self.row_value(qp, c, &q) * self.row_norm_inv(c);
            self.fwd[i] = -(res[i] + aq) - dot(&self.l[i][..i], &self.fwd[..i]);
        }
        self.reuse = 0;
        for i in 0..k {
            self.lam_star[i] = self.fwd[i] / self.dg[i];
        }
        back_substitute(&self.l, &mut self.lam_star[..k]);
        // δz = −(q + Σ δλ p).
        for i in 0..k {
            self.axpy_direction(self.ws[i], self.lam_star[i], &mut q);
        }
        for i in 0..k {
            self.lam[i] += self.lam_star[i];
        }
        for i in 0..n {
            self.z[i] -= q[i];
        }
    }

    fn multipliers(&mut self) {
        self.y_s.fill(0.0);
        self.y_g.fill(0.0);
        let inv = 1.0 / self.obj_scale;
        for i in 0..self.n_active {
            let c = self.ws[i];
            let y = self.lam[i] * self.row_norm_inv(c) * inv;
            if c < NZ {
                self.y_s[c] = y;
            } else {
                self.y_g[c - NZ] = y;
            }
        }
    }
}

impl<const NZ: usize, const NM: usize> Default for ActiveSet<NZ, NM> {
    fn default() -> Self {
        Self::new(ActiveSetSettings::default())
    }
}

impl<const NZ: usize, const NM: usize> QpSolver<NZ, NM> for ActiveSet<NZ, NM> {
    fn setup(&mut self, qp: &DenseQp<NZ, NM>) -> Result<(), MpcError> {
        let (n, m) = (qp.n, qp.m);
        if n > NZ {
            return Err(MpcError::DecisionCapacity {
                needed: n,
                capacity: NZ,
            });
        }
        if m > NM {
            return Err(MpcError::ConstraintCapacity {
                needed: m,
                capacity: NM,
            });
        }
        self.settings.validate()?;
        // Remember the working set to refactorise it for the new rows.
        let mut kept = 0;
        if self.settings.warm_start {
            for i in 0..self.n_active {
                let c = self.ws[i];
                if (c < NZ && c < n) || (c >= NZ && c - NZ < m) {
                    self.scratch_ids[kept] = c;
                    self.upper[kept] = self.upper[i];
                    kept += 1;
                }
            }
        }
        self.reset();
        self.n = n;
        self.m = m;
        if n == 0 {
            return Ok(());
        }
        let mut hmax: f64 = 0.0;
        for i in 0..n {
            if !qp.h[i][i].is_finite() {
                return Err(MpcError::NonFiniteData("Hessian"));
            }
            hmax = hmax.max(qp.h[i][i]);
        }
        if hmax <= 0.0 {
            return Err(MpcError::NotPositiveDefinite);
        }
        self.obj_scale = 1.0 / hmax;
        // Cholesky H·s = Lc Lcᵀ: strictly lower part in `lc`, the diagonal's
        // reciprocals in `ld_inv`.
        let s = self.obj_scale;
        for j in 0..n {
            let d = qp.h[j][j] * s - dot(&self.lc[j][..j], &self.lc[j][..j]);
            if d.is_nan() || d <= 0.0 {
                return Err(MpcError::NotPositiveDefinite);
            }
            let djj = libm::sqrt(d);
            let inv = 1.0 / djj;
            self.ld_inv[j] = inv;
            for i in j + 1..n {
                let x =
                    0.5 * (qp.h[i][j] + qp.h[j][i]) * s - dot(&self.lc[i][..j], &self.lc[j][..j]);
                self.lc[i][j] = x * inv;
            }
        }
        // Rows of `(s·H)⁻¹` are built lazily (see [`ActiveSet::build_hinv_column`]). The
        // entries of `R⁻¹ = Lc⁻ᵀ` are bounded by `|Lc⁻¹| ≤ M(Lc)⁻¹` (M the comparison
        // matrix; Higham, Accuracy and Stability, Thm 8.12): `|(R⁻¹)_ij| ≤ y_j` with
        // `M(Lc) y = 1`, so every row of `R⁻¹` has norm at most `√Y`, `Y = Σ y_j²`.
        self.rn_inv[..n].fill(UNBUILT);
        self.phase = 0;
        let mut y = [0.0; NZ];
        let mut yy = 0.0;
        for j in 0..n {
            let mut acc = 1.0;
            for t in 0..j {
                acc += libm::fabs(self.lc[j][t]) * y[t];
            }
            y[j] = acc * self.ld_inv[j];
            yy += y[j] * y[j];
        }
        // General rows are built lazily (see [`ActiveSet::build_row`]): here only the
        // support of each row of `A` (first and last nonzero, longest interior run of
        // zeros; the previous setup's is kept while it still covers every nonzero, as
        // it does when only the model changes) and the mark `mn = UNBUILT`. A row whose
        // norm could overflow (by the bound `‖a R⁻¹‖² ≤ ‖a‖₁² Y`) or that holds a
        // non-finite entry is built now, so that setup still reports it.
        for g in 0..m {
            let a = &qp.a[g];
            let [lo, glo, ghi, hi] = self.support[g];
            let kept_support = hi <= n
                && if lo == hi {
                    is_zero(&a[..n])
                } else {
                    a[lo] != 0.0
                        && a[hi - 1] != 0.0
                        && is_zero(&a[..lo])
                        && is_zero(&a[glo..ghi])
                        && is_zero(&a[hi..n])
                };
            let mut bound = 0.0;
            if kept_support {
                for x in a[lo..glo].iter().chain(&a[ghi..hi]) {
                    bound += libm::fabs(*x);
                }
            } else {
                let (mut first, mut last, mut gap) = (usize::MAX, 0, (0, 0));
                for i in 0..n {
                    if a[i] != 0.0 {
                        bound += libm::fabs(a[i]);
                        if first == usize::MAX {
                            first = i;
                        } else if i - last - 1 > gap.1 - gap.0 {
                            gap = (last + 1, i);
                        }
                        last = i;
                    }
                }
                self.support[g] = if first == usize::MAX {
                    [0; 4]
                } else if gap.1 > gap.0 {
                    [first, gap.0, gap.1, last + 1]
                } else {
                    [first, last + 1, last + 1, last + 1]
                };
            }
            let [lo, _, _, hi] = self.support[g];
            if lo == hi {
                self.mn_inv[g] = 0.0;
            } else if (bound * bound * yy).is_finite() {
                self.mn_inv[g] = UNBUILT;
            } else if !self.build_row(qp, g).is_finite() {
                return Err(MpcError::NonFiniteData("constraint matrix"));
            }
        }
        self.zero_rows = self.mn_inv[..m].contains(&0.0);
        // Twin rows (see `twin`): the row before, bit for bit, but in the last column.
        for g in 0..m {
            let [lo, _, _, hi] = self.support[g];
            self.twin[g] = g > 0
                && lo < hi
                && self.support[g - 1] == self.support[g]
                && qp.a[g][lo..hi - 1]
                    .iter()
                    .zip(&qp.a[g - 1][lo..hi - 1])
                    .all(|(x, y)| x.to_bits() == y.to_bits());
        }
        // Rebuild the kept working set.
        for i in 0..kept {
            let c = self.scratch_ids[i];
            let up = self.upper[i];
            if c >= NZ {
                if self.mn_inv[c - NZ] == 0.0 {
                    continue;
                }
                self.ensure_row(qp, c - NZ);
            } else {
                self.ensure_simple(c);
            }
            // Rows that became dependent under the new matrices are left out.
            self.try_append(qp, c, up, 0.0);
        }
        Ok(())
    }

    fn solve(&mut self, qp: &DenseQp<NZ, NM>) -> SolveInfo {
        let (n, m) = (self.n, self.m);
        if n == 0 {
            return SolveInfo::default();
        }
        // The unconstrained minimiser z_u = −(s·H)⁻¹ f·s. Only the working set's rows
        // need their bounds in the least-distance problem; every other row is tested in
        // the QP's units.
        if self.phase == LAZY_SOLVES {
            self.complete_hinv();
        }
        self.phase = (self.phase + 1).min(LAZY_SOLVES + 1);
        let mut zu = [0.0; NZ];
        for i in 0..n {
            zu[i] = -qp.f[i] * self.obj_scale;
        }
        self.hinv_solve(&mut zu);
        self.zu = zu;
        // `hi − lo ≥ 0` is false for `lo > hi`, for a lower bound of +∞ or an upper
        // bound of −∞ (∞ − ∞ is NaN) and for a NaN bound. (A loop that stops at the
        // first failure: a branch-free one unrolls into more code than a
        // microcontroller's flash budget leaves.)
        let simple = qp.lb[..n].iter().zip(&qp.ub[..n]);
        let general = qp.bl[..m].iter().zip(&qp.bu[..m]);
        let mut consistent = simple.chain(general).all(|(lo, hi)| hi - lo >= 0.0);
        // An all-zero row holds only if its bounds take in 0.
        if self.zero_rows {
            for g in 0..m {
                consistent &= (self.mn_inv[g] != 0.0) | ((qp.bl[g] <= 0.0) & (qp.bu[g] >= 0.0));
            }
        }
        // Start from λ = 0 on the previous working set (or an empty one).
        if !self.settings.warm_start {
            self.reset();
        }
        for i in 0..self.n_active {
            self.bnd[i] = self.ldp_bound(qp, self.ws[i], self.upper[i]);
        }
        self.lam[..self.n_active].fill(0.0);
        self.reuse = 0;

        let mut status = if consistent {
            SolveStatus::IterationLimit
        } else {
            SolveStatus::Infeasible
        };
        let mut iterations = 0;
        while consistent && iterations < self.settings.max_iter {
            iterations += 1;
            self.compute_csp();
            if self.remove_blocking() {
                continue;
            }
            self.lam[..self.n_active].copy_from_slice(&self.lam_star[..self.n_active]);
            match self.most_violated(qp) {
                None => {
                    status = SolveStatus::Optimal;
                    break;
                }
                Some((c, up)) => {
                    if !self.add(qp, c, up) {
                        status = SolveStatus::Infeasible;
                        break;
                    }
                }
            }
        }
        if status != SolveStatus::Optimal {
            // Last dual iterate, clipped to the simple bounds.
            self.primal_solution();
            for i in 0..n {
                self.z[i] = self.z[i].max(qp.lb[i]).min(qp.ub[i]);
                if !self.z[i].is_finite() {
                    self.z[i] = if qp.lb[i].is_finite() {
                        qp.lb[i]
                    } else if qp.ub[i].is_finite() {
                        qp.ub[i]
                    } else {
                        0.0
                    };
                }
            }
            self.y_s.fill(0.0);
            self.y_g.fill(0.0);
        } else {
            if self.n_active > 0 {
                self.refine(qp);
            }
            self.multipliers();
        }
        SolveInfo { status, iterations }
    }

    fn solution(&self) -> &[f64; NZ] {
        &self.z
    }
}

/// How far `val` lies outside `[lo, hi]` and on which side (`true`: above), or `None`
/// inside (and for NaN).
#[inline]
fn excess(val: f64, lo: f64, hi: f64) -> Option<(f64, bool)> {
    if val > hi {
        Some((val - hi, true))
    } else if val < lo {
        Some((lo - val, false))
    } else {
        None
    }
}

/// Solves after a setup that use `Lc` and the columns of `(s·H)⁻¹` built so far before
/// the rest of `(s·H)⁻¹` is built. Building it costs about as much as a few solves and
/// saves a little in each solve after it, so it pays only where one factor serves
/// many solves: a fixed model (the Grub's, the CARR's) builds it once, while a model
/// kept for a few ticks between setups (King Louie re-condensing only when its
/// model moved) never does. On the shortened King Louie run at re-condensing
/// tolerance 5e-4, completing at the second solve, the fourth, the ninth, the 21st or
/// never took 233.1 M / 220.0 M / 215.1 M / 214.5 M / 214.3 M instructions.
const LAZY_SOLVES: u8 = 8;

/// `aᵀ b` over the shorter length, with four partial sums: a single running sum is
/// bound by the latency of the floating-point add, four keep the adder busy (and map
/// onto SIMD lanes). The grouping is fixed, so results are deterministic.
#[inline(always)]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    let mut acc = [0.0; 4];
    for (x, y) in ca.zip(cb) {
        acc[0] += x[0] * y[0];
        acc[1] += x[1] * y[1];
        acc[2] += x[2] * y[2];
        acc[3] += x[3] * y[3];
    }
    let mut s = (acc[0] + acc[2]) + (acc[1] + acc[3]);
    for (x, y) in ra.iter().zip(rb) {
        s += x * y;
    }
    s
}

/// Solves `Lᵀ x = b` in place for the unit lower-triangular `L` (strictly lower part
/// of the leading `x.len()` rows), column by column: each solved entry is subtracted
/// from the ones above it with one contiguous axpy over a row of `L`.
#[inline]
fn back_substitute<const NZ: usize>(l: &[[f64; NZ]; NZ], x: &mut [f64]) {
    for j in (1..x.len()).rev() {
        let (head, tail) = x.split_at_mut(j);
        axpy(-tail[0], &l[j][..j], head);
    }
}

/// Solves `Lc x = b` in place (`Lc`: strictly lower part of the leading `x.len()`
/// rows of `rs`, the diagonal's reciprocals `ld_inv`), row by row with one dot
/// product each.
#[inline]
fn lc_solve<const NZ: usize>(rs: &[[f64; NZ]; NZ], ld_inv: &[f64; NZ], x: &mut [f64]) {
    for j in 0..x.len() {
        let (head, tail) = x.split_at_mut(j);
        tail[0] = (tail[0] - dot(&rs[j][..j], head)) * ld_inv[j];
    }
}

/// Solves `Lcᵀ x = b` in place, column by column: each solved entry is subtracted
/// from the ones above it with one contiguous axpy over a row of `Lc`.
#[inline]
fn lct_solve<const NZ: usize>(rs: &[[f64; NZ]; NZ], ld_inv: &[f64; NZ], x: &mut [f64]) {
    for j in (0..x.len()).rev() {
        let (head, tail) = x.split_at_mut(j);
        tail[0] *= ld_inv[j];
        axpy(-tail[0], &rs[j][..j], head);
    }
}

/// All entries are zero (either sign).
#[inline]
fn is_zero(x: &[f64]) -> bool {
    x.iter().all(|v| *v == 0.0)
}

#[inline]
fn axpy(a: f64, x: &[f64], y: &mut [f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += a * xi;
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::testutil::Rng;

    /// A random strictly convex QP with `n` variables and `m` rows whose bounds cut
    /// through the unconstrained minimiser (so constraints are active) but contain a
    /// known feasible point.
    pub(crate) fn random_qp<const NZ: usize, const NM: usize>(
        rng: &mut Rng,
        n: usize,
        m: usize,
    ) -> DenseQp<NZ, NM> {
        let mut qp = DenseQp::<NZ, NM>::new();
        qp.n = n;
        qp.m = m;
        // H = GᵀG + 0.1 I.
        let mut g = [[0.0; NZ]; NZ];
        for row in g.iter_mut().take(n) {
            for x in row.iter_mut().take(n) {
                *x = rng.uniform(-1.0, 1.0);
            }
        }
        for i in 0..n {
            for j in 0..n {
                qp.h[i][j] = (0..n).map(|k| g[k][i] * g[k][j]).sum::<f64>();
            }
            qp.h[i][i] += 0.1;
            qp.f[i] = rng.uniform(-3.0, 3.0);
        }
        // A feasible point z0 in [-1, 1]; bounds around it.
        let z0: [f64; NZ] =
            core::array::from_fn(|i| if i < n { rng.uniform(-0.5, 0.5) } else { 0.0 });
        for i in 0..n {
            qp.lb[i] = z0[i] - rng.uniform(0.0, 1.0);
            qp.ub[i] = z0[i] + rng.uniform(0.0, 1.0);
            if rng.uniform(0.0, 1.0) < 0.2 {
                qp.lb[i] = f64::NEG_INFINITY;
            }
        }
        for r in 0..m {
            for j in 0..n {
                qp.a[r][j] = rng.uniform(-1.0, 1.0);
            }
            let az: f64 = (0..n).map(|j| qp.a[r][j] * z0[j]).sum();
            qp.bl[r] = az - rng.uniform(0.0, 0.5);
            qp.bu[r] = az + rng.uniform(0.0, 0.5);
            if rng.uniform(0.0, 1.0) < 0.3 {
                qp.bu[r] = f64::INFINITY;
            }
        }
        qp
    }

    /// The refinement is skipped only where it would not help: on QPs from well to
    /// badly conditioned (`H = GᵀG + δ I` with `G` of rank `n − 3`, `κ(H)` ≈ 1e2 to
    /// 1e10) with linear terms from 1 to 1e7 (the stiff penalties the step is for),
    /// the default's KKT residuals are within twice those of refining every point, or
    /// under `refine_tol`; where the cancellation costs digits (a stiff `f` on a
    /// well-conditioned `H`), the default refines and reaches the same accuracy.
    #[test]
    fn refinement_is_skipped_only_where_it_would_not_help() {
        let tol = ActiveSetSettings::default().refine_tol;
        let always = ActiveSetSettings {
            refine_tol: 0.0,
            ..ActiveSetSettings::default()
        };
        let (mut compared, mut refined_helped) = (0, 0);
        for e in 2..=10 {
            for p in 0..=7 {
                for seed in 0..12 {
                    let mut rng = Rng(seed * 1000 + e * 10 + p);
                    let (n, m) = (12, 10);
                    let mut qp = random_qp::<12, 10>(&mut rng, n, m);
                    let mut g = [[0.0; 12]; 12];
                    for row in g.iter_mut().take(n - 3) {
                        for x in row.iter_mut().take(n) {
                            *x = rng.uniform(-1.0, 1.0);
                        }
                    }
                    for i in 0..n {
                        for j in 0..n {
                            qp.h[i][j] = (0..n).map(|k| g[k][i] * g[k][j]).sum::<f64>();
                        }
                        qp.h[i][i] += 10f64.powi(-(e as i32));
                        qp.f[i] *= 10f64.powi(p as i32);
                    }
                    let residual = |settings: ActiveSetSettings| {
                        let mut s = ActiveSet::<12, 10>::new(settings);
                        s.setup(&qp).unwrap();
                        // Past the lazy solves, on the completed inverse too.
                        for _ in 0..=LAZY_SOLVES {
                            s.solve(&qp);
                        }
                        let info = s.solve(&qp);
                        let r = qp.kkt_residuals(
                            s.solution(),
                            s.bound_multipliers(),
                            s.row_multipliers(),
                        );
                        info.status.is_optimal().then_some(r.max())
                    };
                    let (Some(d), Some(a)) =
                        (residual(ActiveSetSettings::default()), residual(always))
                    else {
                        continue;
                    };
                    compared += 1;
                    assert!(
                        d <= (2.0 * a).max(tol),
                        "κ ≈ 1e{e}, f × 1e{p}, seed {seed}: {d:e} against {a:e} refined"
                    );
                    refined_helped += (a < 0.5 * d) as usize;
                }
            }
        }
        assert!(compared > 600, "{compared} optimal pairs");
        // The skipped steps are not all harmless by accident: refining helps somewhere.
        assert!(refined_helped > 0);
    }

    /// An all-zero row is skipped by the row test: with bounds that take in 0 it
    /// changes nothing (the same solution as the QP without it, also right after a
    /// twin pair), and with bounds that do not the QP is infeasible.
    #[test]
    fn an_all_zero_row_changes_nothing_or_makes_the_qp_infeasible() {
        let mut optimal = 0;
        for seed in 0..20 {
            let mut rng = Rng(100 + seed);
            let (n, m) = (6, 6);
            let mut with = random_qp::<6, 7>(&mut rng, n, m);
            // Rows 0 and 1 a twin pair, then the zero row as row 2.
            with.a[1] = with.a[0];
            with.a[1][n - 1] += 1.0;
            let without = with.clone();
            for r in (2..m).rev() {
                with.a[r + 1] = with.a[r];
                with.bl[r + 1] = with.bl[r];
                with.bu[r + 1] = with.bu[r];
            }
            with.m = m + 1;
            with.a[2] = [0.0; 6];
            (with.bl[2], with.bu[2]) = (-1.0, 0.5);
            let solve = |qp: &DenseQp<6, 7>| {
                let mut s = ActiveSet::<6, 7>::default();
                s.setup(qp).unwrap();
                let info = s.solve(qp);
                (info.status, *s.solution())
            };
            let (a, za) = solve(&with);
            let (b, zb) = solve(&without);
            assert_eq!(a, b, "seed {seed}");
            if b != SolveStatus::Optimal {
                // The pair made the random bounds inconsistent.
                continue;
            }
            optimal += 1;
            for i in 0..n {
                assert!(
                    (za[i] - zb[i]).abs() <= 1e-9 * (1.0 + zb[i].abs()),
                    "seed {seed}"
                );
            }
            with.bl[2] = 0.1;
            assert_eq!(solve(&with).0, SolveStatus::Infeasible, "seed {seed}");
        }
        assert!(optimal >= 10, "{optimal} feasible QPs");
    }

    #[test]
    fn twin_rows_share_their_prediction_and_change_nothing() {
        // Rows in pairs as soft output bounds come: the same numbers but in the last
        // column (the slack's ±1), one an upper and one a lower bound.
        let mut active_rows = 0;
        for seed in 0..40 {
            let mut rng = Rng(seed);
            let (n, m) = (9, 12);
            let mut paired = random_qp::<10, 12>(&mut rng, n, m);
            // The last variable is the slack: ε ≥ 0, so every pair can be met.
            paired.lb[n - 1] = 0.0;
            paired.ub[n - 1] = f64::INFINITY;
            for r in (0..m).step_by(2) {
                let level = paired.bl[r];
                paired.a[r][n - 1] = -1.0;
                paired.a[r + 1] = paired.a[r];
                paired.a[r + 1][n - 1] = 1.0;
                (paired.bl[r], paired.bu[r]) = (f64::NEG_INFINITY, level + 0.2);
                (paired.bl[r + 1], paired.bu[r + 1]) = (level, f64::INFINITY);
            }
            // The same rows, evens first: no row follows its twin.
            let mut apart = paired.clone();
            for (k, r) in (0..m).step_by(2).chain((1..m).step_by(2)).enumerate() {
                apart.a[k] = paired.a[r];
                apart.bl[k] = paired.bl[r];
                apart.bu[k] = paired.bu[r];
            }
            if seed == 0 {
                // A bound no point meets is infeasible, not a NaN.
                let mut never = paired.clone();
                never.bl[1] = f64::INFINITY;
                let mut u = ActiveSet::<10, 12>::default();
                u.setup(&never).unwrap();
                assert_eq!(u.solve(&never).status, SolveStatus::Infeasible);
            }
            let mut s = ActiveSet::<10, 12>::default();
            let mut t = ActiveSet::<10, 12>::default();
            s.setup(&paired).unwrap();
            t.setup(&apart).unwrap();
            assert!((0..m).all(|r| s.twin[r] == (r % 2 == 1)), "seed {seed}");
            assert!(t.twin.iter().all(|x| !x));
            for _ in 0..2 {
                assert_eq!(s.solve(&paired).status, SolveStatus::Optimal);
                assert_eq!(t.solve(&apart).status, SolveStatus::Optimal);
                assert_kkt(&paired, &s, 1e-9);
                assert_kkt(&apart, &t, 1e-9);
                active_rows += s.row_multipliers()[..m]
                    .iter()
                    .filter(|y| **y != 0.0)
                    .count();
                for i in 0..n {
                    let (a, b) = (s.solution()[i], t.solution()[i]);
                    assert!(
                        (a - b).abs() <= 1e-9 * (1.0 + b.abs()),
                        "seed {seed}, z{i}: {a} vs {b}"
                    );
                }
            }
        }
        assert!(active_rows > 0, "no row was ever active");
    }

    fn assert_kkt<const NZ: usize, const NM: usize>(
        qp: &DenseQp<NZ, NM>,
        s: &ActiveSet<NZ, NM>,
        tol: f64,
    ) {
        let r = qp.kkt_residuals(s.solution(), s.bound_multipliers(), s.row_multipliers());
        assert!(r.max() <= tol, "KKT residuals {r:?}");
    }

    #[test]
    fn unconstrained_equals_newton_step() {
        let mut qp = DenseQp::<3, 1>::new();
        qp.n = 3;
        qp.h = [[4.0, 1.0, 0.0], [1.0, 3.0, 0.5], [0.0, 0.5, 2.0]];
        qp.f = [1.0, -2.0, 0.5];
        let mut s = ActiveSet::<3, 1>::default();
        s.setup(&qp).unwrap();
        let info = s.solve(&qp);
        assert_eq!(info.status, SolveStatus::Optimal);
        // H z = −f by hand (Cramer's rule).
        let h = nalgebra::Matrix3::from_fn(|i, j| qp.h[i][j]);
        let z = h.lu().solve(&-nalgebra::Vector3::from(qp.f)).unwrap();
        for i in 0..3 {
            assert!((s.solution()[i] - z[i]).abs() < 1e-13);
        }
        assert_eq!(s.active_count(), 0);
    }

    #[test]
    fn box_constrained_separable_is_clipped_newton_step() {
        // Diagonal H: the solution is the clipped unconstrained minimiser.
        let mut qp = DenseQp::<4, 0>::new();
        qp.n = 4;
        for i in 0..4 {
            qp.h[i][i] = (i + 1) as f64;
            qp.f[i] = [-5.0, 3.0, 0.2, -0.1][i];
            qp.lb[i] = -1.0;
            qp.ub[i] = 1.0;
        }
        let mut s = ActiveSet::<4, 0>::default();
        s.setup(&qp).unwrap();
        assert!(s.solve(&qp).status.is_optimal());
        let expect = [1.0, -1.0, -0.2 / 3.0, 0.025];
        for i in 0..4 {
            assert!((s.solution()[i] - expect[i]).abs() < 1e-14, "{i}");
        }
        assert!((s.bound_multipliers()[0] - 4.0).abs() < 1e-12); // −(h z + f) = 4
        assert!((s.bound_multipliers()[1] + 1.0).abs() < 1e-12);
        assert_kkt(&qp, &s, 1e-12);
    }

    #[test]
    fn random_problems_meet_kkt_cold_and_warm() {
        let mut rng = Rng(7);
        for trial in 0..300 {
            let n = 1 + (rng.next_u64() % 12) as usize;
            let m = (rng.next_u64() % 16) as usize;
            let qp = random_qp::<12, 16>(&mut rng, n, m);
            let mut s = ActiveSet::<12, 16>::default();
            s.setup(&qp).unwrap();
            let info = s.solve(&qp);
            assert_eq!(info.status, SolveStatus::Optimal, "trial {trial}");
            assert_kkt(&qp, &s, 1e-9);
            // Warm re-solve of the same problem: one iteration, same answer.
            let z = *s.solution();
            let info2 = s.solve(&qp);
            assert!(info2.status.is_optimal());
            assert!(info2.iterations <= 1 + s.active_count() as u32);
            for i in 0..n {
                assert!((s.solution()[i] - z[i]).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn dependent_rows_take_the_singular_step() {
        // Three rows on two variables all active: z1 ≤ 0, z2 ≤ 0, z1 + z2 ≤ 0, with
        // the minimiser far in the positive quadrant: the third row is dependent.
        let mut qp = DenseQp::<2, 3>::new();
        qp.n = 2;
        qp.m = 3;
        qp.h = [[1.0, 0.0], [0.0, 1.0]];
        qp.f = [-1.0, -2.0];
        qp.a = [[1.0, 1.0], [1.0, 0.0], [0.0, 1.0]];
        qp.bu = [0.0, 0.0, 0.0];
        let mut s = ActiveSet::<2, 3>::default();
        s.setup(&qp).unwrap();
        assert!(s.solve(&qp).status.is_optimal());
        assert!(s.solution()[0].abs() < 1e-12 && s.solution()[1].abs() < 1e-12);
        assert_kkt(&qp, &s, 1e-12);
    }

    #[test]
    fn inconsistent_bounds_are_reported_and_the_iterate_is_clipped() {
        let mut qp = DenseQp::<2, 1>::new();
        qp.n = 2;
        qp.m = 1;
        qp.h = [[1.0, 0.0], [0.0, 1.0]];
        qp.lb = [0.0, 0.0];
        qp.ub = [1.0, 1.0];
        qp.a = [[1.0, 1.0]];
        qp.bl = [3.0]; // z1 + z2 ≥ 3 with both ≤ 1
        let mut s = ActiveSet::<2, 1>::default();
        s.setup(&qp).unwrap();
        let info = s.solve(&qp);
        assert_eq!(info.status, SolveStatus::Infeasible);
        for i in 0..2 {
            assert!((0.0..=1.0).contains(&s.solution()[i]));
        }
    }

    #[test]
    fn iteration_cap_returns_clipped_iterate() {
        let mut rng = Rng(99);
        let qp = random_qp::<10, 10>(&mut rng, 10, 10);
        let settings = ActiveSetSettings {
            max_iter: 1,
            ..ActiveSetSettings::default()
        };
        let mut s = ActiveSet::<10, 10>::new(settings);
        s.setup(&qp).unwrap();
        let info = s.solve(&qp);
        assert_eq!(info.status, SolveStatus::IterationLimit);
        for i in 0..10 {
            let z = s.solution()[i];
            assert!(z.is_finite() && z >= qp.lb[i] && z <= qp.ub[i]);
        }
    }

    #[test]
    fn indefinite_hessian_is_rejected() {
        let mut qp = DenseQp::<2, 0>::new();
        qp.n = 2;
        qp.h = [[1.0, 2.0], [2.0, 1.0]];
        let mut s = ActiveSet::<2, 0>::default();
        assert_eq!(s.setup(&qp), Err(MpcError::NotPositiveDefinite));
    }

    #[test]
    fn memory_formula_matches_layout() {
        assert_eq!(
            ActiveSet::<12, 16>::MEMORY_BYTES,
            core::mem::size_of::<ActiveSet<12, 16>>()
        );
        assert_eq!(
            ActiveSet::<3, 1>::MEMORY_BYTES,
            core::mem::size_of::<ActiveSet<3, 1>>()
        );
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(200))]
        /// KKT conditions to 1e-9 on random strictly convex QPs of any size within the
        /// capacity, with a random share of infinite bounds, cold and warm.
        #[test]
        fn kkt_holds_on_random_qps(seed in 0u64..u64::MAX, n in 1usize..=16, m in 0usize..=24, warm in proptest::bool::ANY) {
            let mut rng = Rng(seed);
            let qp = random_qp::<16, 24>(&mut rng, n, m);
            let mut s = ActiveSet::<16, 24>::new(ActiveSetSettings { warm_start: warm, ..ActiveSetSettings::default() });
            s.setup(&qp).unwrap();
            for _ in 0..2 {
                let info = s.solve(&qp);
                proptest::prop_assert_eq!(info.status, SolveStatus::Optimal);
                let r = qp.kkt_residuals(s.solution(), s.bound_multipliers(), s.row_multipliers());
                proptest::prop_assert!(r.max() <= 1e-9, "{:?}", r);
            }
        }
    }
}
