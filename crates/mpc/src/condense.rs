//! Condensing: the MPC problem over the horizon as one dense QP in the moves.
//!
//! With the free response `x^f_{k+1} = A x^f_k + d_k`, `x^f_0 = x₀`, the outputs are
//! `y_k = C x^f_k + Σ_j Γ_{k,j} u_j` with the Markov parameters `G_i = C Aⁱ B`:
//! `Γ_{k,j} = G_{k−1−j}` for a free move `j < N_u − 1`, and for the last free move,
//! which is held to the end of the horizon, the sum `Σ_{i ≤ k−N_u} G_i`. The decision
//! vector is `z = [ũ_0, …, ũ_{N_u−1}, ε̃]` in solver units (see [`Scaling`]), and half
//! the cost of [`Weights`] becomes `½ zᵀ H z + fᵀ z` with
//!
//! ```text
//! H = Γᵀ Q̄ Γ + R̄ + Dᵀ R̄_Δ D (+ ρ₂ on the slacks),
//! f = Γᵀ Q̄ (y^f − s) − E₀ᵀ R_Δ u₋₁ (+ ρ/2 on the slacks),
//! ```
//!
//! where `D` differences consecutive moves, `R̄` counts the held move `N − N_u + 1`
//! times and `E₀` picks the first move. `H` and the constraint rows depend only on the
//! model, weights and limits; a step recomputes `f` and the bounds, and nothing else.
//! With soft output rows or a drift that varies over the horizon, it forms the free
//! response (`N` products with `A`) and sums `f` over it, `O(N·N_u·NY·NU + N·NX²)`
//! operations. Without soft rows and with a held drift, it reads `f` from gains the
//! condensing pass leaves (`f = F_x x₀ + F_d d − P s_N` and a term per setpoint change
//! in the horizon): `O(N_u·NU·NX + N·NY)`.
//!
//! Rows of the QP, in this order: rate limits `|ũ_j − ũ_{j−1}| ≤ δ̃` for
//! `j = 1 … N_u−1` (inputs with a finite limit only), then soft output bounds for
//! `k = 1 … N`, each bounded output contributing `y_k − ε ≤ y_max` and/or
//! `y_k + ε ≥ y_min`. The first move's rate limit is folded into its simple bounds.

use crate::error::MpcError;
use crate::mpc::Preview;
use crate::problem::{Limits, LinearModel, Scaling, Weights};
use crate::qp::DenseQp;
use nalgebra::{SMatrix, SVector};

/// `x y` by explicit loops: at a prediction's sizes nalgebra's general product costs
/// several times its arithmetic, and condensing runs these once per horizon step.
#[inline(always)]
fn mul<const R: usize, const K: usize, const C: usize>(
    x: &SMatrix<f64, R, K>,
    y: &SMatrix<f64, K, C>,
) -> SMatrix<f64, R, C> {
    let mut out = SMatrix::<f64, R, C>::zeros();
    for j in 0..C {
        for i in 0..R {
            out[(i, j)] = dot_from(K, |k| x[(i, k)] * y[(k, j)]);
        }
    }
    out
}

/// `out += xᵀ y` by explicit loops (see [`mul`]).
#[inline(always)]
fn add_tr_mul<const K: usize, const R: usize, const C: usize>(
    out: &mut SMatrix<f64, R, C>,
    x: &SMatrix<f64, K, R>,
    y: &SMatrix<f64, K, C>,
) {
    for j in 0..C {
        for i in 0..R {
            out[(i, j)] += dot_from(K, |k| x[(k, i)] * y[(k, j)]);
        }
    }
}

/// `Σ_{k < len} term(k)` summed in order from the first term (not from `0.0`, whose
/// addition is an instruction that can change nothing but the sign of a zero: at
/// `NY = 1` every product here is one term).
#[inline(always)]
fn dot_from(len: usize, term: impl Fn(usize) -> f64) -> f64 {
    if len == 0 {
        return 0.0;
    }
    let mut s = term(0);
    for k in 1..len {
        s += term(k);
    }
    s
}

/// The condensed QP of one MPC problem, with everything needed to refresh it each step.
#[derive(Clone, Debug)]
pub struct Condensed<
    const NX: usize,
    const NU: usize,
    const NY: usize,
    const N: usize,
    const NZ: usize,
    const NM: usize,
> {
    /// `A` (state units are untouched by scaling).
    a: SMatrix<f64, NX, NX>,
    /// `B diag(input scale)`.
    b: SMatrix<f64, NX, NU>,
    /// `diag(output scale)⁻¹ C`.
    c: SMatrix<f64, NY, NX>,
    q: SMatrix<f64, NY, NY>,
    q_terminal: SMatrix<f64, NY, NY>,
    r: SMatrix<f64, NU, NU>,
    r_delta: SMatrix<f64, NU, NU>,
    u_min: SVector<f64, NU>,
    u_max: SVector<f64, NU>,
    du_max: SVector<f64, NU>,
    y_min: SVector<f64, NY>,
    y_max: SVector<f64, NY>,
    soft_linear: f64,
    soft_quadratic: f64,
    scaling: Scaling<NU, NY>,
    /// Prediction horizon in use (`1 ≤ horizon ≤ N`, the capacity). Loops over it
    /// run as `(0..N).take(horizon)`: the bound `N` keeps their code as fast as when the
    /// horizon was the constant `N` (a Cortex-M7 measures the difference).
    horizon: usize,
    nc: usize,
    /// Slack index (0-based among the slacks) of each output, `usize::MAX` if unbounded.
    slack_of: [usize; NY],
    ns: usize,
    m_rate: usize,
    markov: [SMatrix<f64, NY, NU>; N],
    markov_sum: [SMatrix<f64, NY, NU>; N],
    y_free: [SVector<f64, NY>; N],
    /// Weighted output errors of the free response, `Q_k (y_free,k − r_k)` (scaled).
    error: [SVector<f64, NY>; N],
    /// The linear term's gains on the state and on a held drift, one row per move
    /// variable: `f = F_x x₀ + F_d d + (setpoint terms) − …` (see [`Self::update`]).
    f_state: [[f64; NX]; NZ],
    f_drift: [[f64; NX]; NZ],
    /// `Σ_k Γ_{k+1, jj}ᵀ Q_k` over the whole column of move block `jj`, one row per
    /// move variable: the linear term's gain on a setpoint held from `jj` on.
    f_setpoint: [[f64; NY]; NZ],
    /// `y_free` is not stored: the last update took the closed form from this state
    /// and held drift (see [`Self::free_output`]).
    free_from: Option<(SVector<f64, NX>, SVector<f64, NX>)>,
    /// The QP (`H`, `A` fixed between setups; `f` and bounds refreshed by `update`).
    pub(crate) qp: DenseQp<NZ, NM>,
}

impl<
        const NX: usize,
        const NU: usize,
        const NY: usize,
        const N: usize,
        const NZ: usize,
        const NM: usize,
    > Condensed<NX, NU, NY, N, NZ, NM>
{
    /// Condenses the problem over `horizon` steps (`1 ≤ horizon ≤ N`, the capacity)
    /// with control horizon `nc` (`1 ≤ nc ≤ horizon`).
    pub fn new(
        model: &LinearModel<NX, NU, NY>,
        weights: &Weights<NU, NY>,
        limits: &Limits<NU, NY>,
        scaling: &Scaling<NU, NY>,
        horizon: usize,
        nc: usize,
    ) -> Result<Self, MpcError> {
        const { assert!(N > 0 && NU > 0, "horizon and input count must be positive") };
        let mut c = Condensed {
            a: SMatrix::zeros(),
            b: SMatrix::zeros(),
            c: SMatrix::zeros(),
            q: SMatrix::zeros(),
            q_terminal: SMatrix::zeros(),
            r: SMatrix::zeros(),
            r_delta: SMatrix::zeros(),
            u_min: SVector::zeros(),
            u_max: SVector::zeros(),
            du_max: SVector::zeros(),
            y_min: SVector::zeros(),
            y_max: SVector::zeros(),
            soft_linear: 0.0,
            soft_quadratic: 0.0,
            scaling: *scaling,
            horizon,
            nc,
            slack_of: [usize::MAX; NY],
            ns: 0,
            m_rate: 0,
            markov: [SMatrix::zeros(); N],
            markov_sum: [SMatrix::zeros(); N],
            y_free: [SVector::zeros(); N],
            error: [SVector::zeros(); N],
            f_state: [[0.0; NX]; NZ],
            f_drift: [[0.0; NX]; NZ],
            f_setpoint: [[0.0; NY]; NZ],
            free_from: None,
            qp: DenseQp::new(),
        };
        c.set_all(model, weights, limits, scaling, horizon, nc)?;
        Ok(c)
    }

    /// Replaces model, weights, limits, scaling and both horizons and rebuilds `H`
    /// and `A` in place. On error nothing usable is left: call again with valid data.
    pub fn set_all(
        &mut self,
        model: &LinearModel<NX, NU, NY>,
        weights: &Weights<NU, NY>,
        limits: &Limits<NU, NY>,
        scaling: &Scaling<NU, NY>,
        horizon: usize,
        nc: usize,
    ) -> Result<(), MpcError> {
        if horizon == 0 || horizon > N {
            return Err(MpcError::InvalidSetting(
                "horizon must be between 1 and the horizon capacity N",
            ));
        }
        if nc == 0 || nc > horizon {
            return Err(MpcError::InvalidSetting(
                "control_horizon must be between 1 and the prediction horizon",
            ));
        }
        model.check()?;
        weights.check()?;
        limits.validate()?;
        scaling.validate()?;
        let (su, sy) = (&scaling.input, &scaling.output);
        self.scaling = *scaling;
        self.horizon = horizon;
        self.nc = nc;
        // Weights and limits into solver units.
        let scale2 = |m: &SMatrix<f64, NU, NU>| {
            SMatrix::<f64, NU, NU>::from_fn(|i, j| su[i] * m[(i, j)] * su[j])
        };
        let scaley = |m: &SMatrix<f64, NY, NY>| {
            SMatrix::<f64, NY, NY>::from_fn(|i, j| sy[i] * m[(i, j)] * sy[j])
        };
        self.q = scaley(&weights.q);
        self.q_terminal = scaley(&weights.q_terminal.unwrap_or(weights.q));
        self.r = scale2(&weights.r);
        self.r_delta = scale2(&weights.r_delta);
        self.u_min = limits.u_min.component_div(su);
        self.u_max = limits.u_max.component_div(su);
        self.du_max = limits.du_max.component_div(su);
        self.y_min = limits.y_min.component_div(sy);
        self.y_max = limits.y_max.component_div(sy);
        self.soft_linear = limits.soft_linear;
        self.soft_quadratic = limits.soft_quadratic;
        // Slacks and row counts.
        self.ns = 0;
        let mut soft_rows_per_step = 0;
        for j in 0..NY {
            let (lo, hi) = (self.y_min[j].is_finite(), self.y_max[j].is_finite());
            self.slack_of[j] = if lo || hi {
                self.ns += 1;
                self.ns - 1
            } else {
                usize::MAX
            };
            soft_rows_per_step += lo as usize + hi as usize;
        }
        self.m_rate = (nc - 1) * self.du_max.iter().filter(|d| d.is_finite()).count();
        let n = NU * nc + self.ns;
        let m = self.m_rate + horizon * soft_rows_per_step;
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
        self.qp.n = n;
        self.qp.m = m;
        self.set_model(model)
    }

    /// Replaces the model (same weights, limits and scaling) and rebuilds `H` and `A`.
    pub fn set_model(&mut self, model: &LinearModel<NX, NU, NY>) -> Result<(), MpcError> {
        model.check()?;
        let (su, sy) = (&self.scaling.input, &self.scaling.output);
        self.a = model.a;
        self.b = SMatrix::from_fn(|i, j| model.b[(i, j)] * su[j]);
        self.c = SMatrix::from_fn(|i, j| model.c[(i, j)] / sy[i]);
        self.build_hessian();
        self.build_rows();
        Ok(())
    }

    /// Decision block `jj`'s column of Γ: `Γ_{kk+1, jj}` for `kk = jj, …, horizon − 1`
    /// (zero above): `G_{kk − jj}` for a free move, the running sum `Σ_{i ≤ kk − jj} G_i`
    /// for the last, held move.
    #[inline]
    fn gamma_column(&self, jj: usize) -> &[SMatrix<f64, NY, NU>] {
        let column = if jj + 1 == self.nc {
            &self.markov_sum
        } else {
            &self.markov
        };
        &column[..self.horizon - jj]
    }

    /// `Γ_{kk+1, jj}` (output at step `kk + 1`, decision block `jj`), `None` if zero.
    #[inline]
    fn gamma(&self, kk: usize, jj: usize) -> Option<&SMatrix<f64, NY, NU>> {
        kk.checked_sub(jj).map(|lag| &self.gamma_column(jj)[lag])
    }

    fn q_at(&self, kk: usize) -> &SMatrix<f64, NY, NY> {
        if kk + 1 == self.horizon {
            &self.q_terminal
        } else {
            &self.q
        }
    }

    /// Adds the `NU × NU` block `blk` at block row `jj`, block column `ii`.
    #[inline]
    fn add_block(&mut self, jj: usize, ii: usize, blk: &SMatrix<f64, NU, NU>) {
        for a in 0..NU {
            for b in 0..NU {
                self.qp.h[jj * NU + a][ii * NU + b] += blk[(a, b)];
            }
        }
    }

    /// The Markov parameters `G_p`, their running sums `S_p`, `H`'s output part and
    /// (without soft output rows) the linear term's gains, in one pass over the horizon.
    ///
    /// `H`'s output part is block `(jj, ii)` for `jj ≤ ii`:
    /// `Σ_{k = ii}^{N−1} Γ_{k+1, jj}ᵀ Q_k Γ_{k+1, ii}`, with `Q_{N−1}` the terminal weight.
    /// The pass carries the rows `c_p = C Aᵖ` (so `G_p = c_p B`). For two free moves at
    /// lag `d = ii − jj`, `G_{p+d} = c_p A^d B`, so the block is `(A^d B)ᵀ W_ii B` with
    /// the output Gramian of the steps after move `ii`,
    /// `W_ii = Σ_{p < N−1−ii} c_pᵀ Q c_p + c_{N−1−ii}ᵀ Q_N c_{N−1−ii}`; its product with
    /// `B`, `Σ c_pᵀ Q G_p`, is a prefix of one running sum, read as the pass reaches
    /// `p = N − 1 − ii`. The held last move's column is `S_p` in place of `G_p`, so its
    /// blocks are `(A^d B)ᵀ V` with `V = Σ_p c_pᵀ Q_p S_p`, and its diagonal block
    /// `Σ_p S_pᵀ Q_p S_p`.
    ///
    /// The free response is `y^f_k = c_{k+1} x₀ + σ_k d` for a held drift `d`, with
    /// `σ_k = Σ_{i ≤ k} c_i`, and `σ_{p+jj} = σ_{jj−1} + σ_p A^{jj}`, so the linear term's
    /// gains come from the same prefixes: free move `jj` has `F_x = (W_jj B)ᵀ A^{jj+1}`,
    /// `F_d = P_jj σ_{jj−1} + (Σ_p G_pᵀ Q_p σ_p) A^{jj}` and setpoint gain
    /// `P_jj = Σ_p G_pᵀ Q_p` (sums to `p = N − 1 − jj`, the last with the terminal weight);
    /// the held move the same with `S_p` for `G_p` (`F_x = Vᵀ A^{N_u}`). A step of the
    /// pass costs `O(NY·NX²)`, whatever `N_u`; the blocks `O(N_u²·NX·NU²)` once.
    fn build_output_hessian(&mut self) {
        let (nc, nh) = (self.nc, self.horizon);
        let (q, qt, a, b) = (self.q, self.q_terminal, self.a, self.b);
        // A^d B for the lags d < N_u (N_u ≤ NZ).
        let mut ab = [SMatrix::<f64, NX, NU>::zeros(); NZ];
        ab[0] = b;
        for d in 1..nc {
            ab[d] = a * ab[d - 1];
        }
        // The rows c_p = C Aᵖ, σ_p = Σ_{i ≤ p} c_i and the Markov parameters first, so
        // that the sums below do not wait on the chain of products with A (the Markov
        // parameters' products fill the chain's latency).
        let mut rows = [SMatrix::<f64, NY, NX>::zeros(); N];
        let mut sigmas = [SMatrix::<f64, NY, NX>::zeros(); N];
        let (mut c, mut sigma) = (self.c, SMatrix::<f64, NY, NX>::zeros());
        let mut sum = SMatrix::<f64, NY, NU>::zeros();
        for p in (0..N).take(nh) {
            rows[p] = c;
            sigma += c;
            sigmas[p] = sigma;
            let g = mul(&c, &b);
            sum += g;
            self.markov[p] = g;
            self.markov_sum[p] = sum;
            c = mul(&c, &a);
        }
        // The held move's column reaches the output at steps p + N_u ≤ N, the last
        // with the terminal weight: V = Σ c_pᵀ Q_p S_p, its diagonal block
        // Σ S_pᵀ Q_p S_p, Σ S_pᵀ Q_p and Σ S_pᵀ Q_p σ_p. The free move ii's sums
        // Σ c_pᵀ Q G_p (= W_ii B) and Σ G_pᵀ Q σ_p are prefixes of running sums, closed
        // by the terminal weight at p = N − 1 − ii (ii ≤ N_u − 2).
        let first_free = nh + 1 - nc;
        let mut v = SMatrix::<f64, NX, NU>::zeros();
        let mut held = SMatrix::<f64, NU, NU>::zeros();
        let mut held_setpoint = SMatrix::<f64, NU, NY>::zeros();
        let mut held_drift = SMatrix::<f64, NU, NX>::zeros();
        let mut wb = SMatrix::<f64, NX, NU>::zeros();
        let mut drift = SMatrix::<f64, NU, NX>::zeros();
        for p in 0..first_free {
            let qs = mul(
                if p + 1 == first_free { &qt } else { &q },
                &self.markov_sum[p],
            );
            add_tr_mul(&mut v, &rows[p], &qs);
            add_tr_mul(&mut held, &self.markov_sum[p], &qs);
            held_setpoint += qs.transpose();
            add_tr_mul(&mut held_drift, &qs, &sigmas[p]);
            let qg = mul(&q, &self.markov[p]);
            add_tr_mul(&mut wb, &rows[p], &qg);
            add_tr_mul(&mut drift, &qg, &sigmas[p]);
        }
        let mut wb_of = [SMatrix::<f64, NX, NU>::zeros(); NZ];
        let mut drift_of = [SMatrix::<f64, NU, NX>::zeros(); NZ];
        let mut setpoint_of = [SMatrix::<f64, NU, NY>::zeros(); NZ];
        for p in first_free..nh {
            let ii = nh - 1 - p;
            let g = self.markov[p];
            let qtg = mul(&qt, &g);
            let mut wbi = wb;
            add_tr_mul(&mut wbi, &rows[p], &qtg);
            for d in 0..=ii {
                self.add_block(ii - d, ii, &(ab[d].tr_mul(&wbi)));
            }
            wb_of[ii] = wbi;
            drift_of[ii] = drift;
            add_tr_mul(&mut drift_of[ii], &qtg, &sigmas[p]);
            // p ≥ first_free ≥ 1: the sum before this step is stored.
            setpoint_of[ii] = (mul(&q, &self.markov_sum[p - 1]) + qtg).transpose();
            let qg = mul(&q, &g);
            add_tr_mul(&mut wb, &rows[p], &qg);
            add_tr_mul(&mut drift, &qg, &sigmas[p]);
        }
        let ii = nc - 1;
        for d in 1..nc {
            self.add_block(ii - d, ii, &(ab[d].tr_mul(&v)));
        }
        self.add_block(ii, ii, &held);
        if self.ns > 0 {
            return;
        }
        let mut power = SMatrix::<f64, NX, NX>::identity(); // A^jj
        for jj in 0..nc {
            let (state, drift_gain, setpoint_gain) = if jj + 1 < nc {
                (wb_of[jj].transpose(), drift_of[jj], setpoint_of[jj])
            } else {
                (v.transpose(), held_drift, held_setpoint)
            };
            let mut f_drift = drift_gain * power;
            if jj > 0 {
                f_drift += setpoint_gain * sigmas[jj - 1];
            }
            power *= a;
            let f_state = state * power;
            for i in 0..NU {
                let r = jj * NU + i;
                for x in 0..NX {
                    self.f_state[r][x] = f_state[(i, x)];
                    self.f_drift[r][x] = f_drift[(i, x)];
                }
                for y in 0..NY {
                    self.f_setpoint[r][y] = setpoint_gain[(i, y)];
                }
            }
        }
    }

    fn build_hessian(&mut self) {
        let (n, nc) = (self.qp.n, self.nc);
        for row in self.qp.h.iter_mut().take(n) {
            row[..n].fill(0.0);
        }
        self.build_output_hessian();
        for jj in 0..nc {
            let last = jj + 1 == nc;
            let r_mult = if last {
                (self.horizon - nc + 1) as f64
            } else {
                1.0
            };
            let rd_mult = if last { 1.0 } else { 2.0 };
            for a in 0..NU {
                for b in 0..NU {
                    self.qp.h[jj * NU + a][jj * NU + b] +=
                        r_mult * self.r[(a, b)] + rd_mult * self.r_delta[(a, b)];
                    if !last {
                        // Coupling of Δu_{jj+1} = u_{jj+1} − u_jj (upper block only).
                        self.qp.h[jj * NU + a][(jj + 1) * NU + b] -= self.r_delta[(a, b)];
                    }
                }
            }
        }
        for j in 0..NY {
            let s = self.slack_of[j];
            if s != usize::MAX {
                let i = NU * nc + s;
                let sy = self.scaling.output[j];
                self.qp.h[i][i] = self.soft_quadratic * sy * sy;
            }
        }
        // Mirror the upper triangle.
        for i in 0..n {
            for j in 0..i {
                self.qp.h[i][j] = self.qp.h[j][i];
            }
        }
    }

    fn build_rows(&mut self) {
        let (n, nc) = (self.qp.n, self.nc);
        for row in self.qp.a.iter_mut().take(self.qp.m) {
            row[..n].fill(0.0);
        }
        // Constant simple bounds (the first move's are refreshed each step).
        for jj in 0..nc {
            for a in 0..NU {
                self.qp.lb[jj * NU + a] = self.u_min[a];
                self.qp.ub[jj * NU + a] = self.u_max[a];
            }
        }
        for s in 0..self.ns {
            self.qp.lb[NU * nc + s] = 0.0;
            self.qp.ub[NU * nc + s] = f64::INFINITY;
        }
        // Rate rows.
        let mut r = 0;
        for jj in 1..nc {
            for a in 0..NU {
                if self.du_max[a].is_finite() {
                    self.qp.a[r][jj * NU + a] = 1.0;
                    self.qp.a[r][(jj - 1) * NU + a] = -1.0;
                    self.qp.bl[r] = -self.du_max[a];
                    self.qp.bu[r] = self.du_max[a];
                    r += 1;
                }
            }
        }
        // Soft output rows (bounds set per step).
        for kk in (0..N).take(self.soft_steps()) {
            for j in 0..NY {
                for (finite, eps_sign) in [
                    (self.y_max[j].is_finite(), -1.0),
                    (self.y_min[j].is_finite(), 1.0),
                ] {
                    if !finite {
                        continue;
                    }
                    for jj in 0..nc.min(kk + 1) {
                        let g = *self.gamma(kk, jj).expect("jj ≤ kk");
                        for a in 0..NU {
                            self.qp.a[r][jj * NU + a] = g[(j, a)];
                        }
                    }
                    self.qp.a[r][NU * nc + self.slack_of[j]] = eps_sign;
                    r += 1;
                }
            }
        }
        debug_assert_eq!(r, self.qp.m);
    }

    /// Refreshes `f` and the bounds for one step. All inputs are physical and finite.
    pub fn update(
        &mut self,
        x0: &SVector<f64, NX>,
        u_prev: &SVector<f64, NU>,
        setpoint: &Preview<'_, SVector<f64, NY>, N>,
        disturbance: &Preview<'_, SVector<f64, NX>, N>,
    ) {
        let nc = self.nc;
        let sy = self.scaling.output;
        let nh = self.horizon;
        match disturbance {
            Preview::Held(d) if self.ns == 0 => {
                self.closed_linear_term(x0, d, setpoint);
                self.free_from = Some((*x0, *d));
            }
            _ => {
                // Free response, then f_jj = Σ_{kk ≥ jj} Γ_{kk+1, jj}ᵀ e_kk summed over kk
                // in order.
                let mut x = *x0;
                for kk in (0..N).take(nh) {
                    x = self.a * x + disturbance.at(kk);
                    self.y_free[kk] = self.c * x;
                }
                for kk in 0..nh {
                    self.error[kk] =
                        self.q_at(kk) * (self.y_free[kk] - setpoint.at(kk).component_div(&sy));
                }
                for jj in 0..nc {
                    let mut fj = SVector::<f64, NU>::zeros();
                    for (g, e) in self.gamma_column(jj).iter().zip(&self.error[jj..nh]) {
                        fj += g.tr_mul(e);
                    }
                    for a in 0..NU {
                        self.qp.f[jj * NU + a] = fj[a];
                    }
                }
                self.free_from = None;
            }
        }
        self.qp.f[NU * nc..self.qp.n].fill(0.0);
        let up = u_prev.component_div(&self.scaling.input);
        let rd = self.r_delta * up;
        for a in 0..NU {
            self.qp.f[a] -= rd[a];
            // First move: box ∩ rate window (box alone if they do not meet).
            let lo = self.u_min[a].max(up[a] - self.du_max[a]);
            let hi = self.u_max[a].min(up[a] + self.du_max[a]);
            if lo <= hi {
                self.qp.lb[a] = lo;
                self.qp.ub[a] = hi;
            } else {
                self.qp.lb[a] = self.u_min[a];
                self.qp.ub[a] = self.u_max[a];
            }
        }
        for j in 0..NY {
            let s = self.slack_of[j];
            if s != usize::MAX {
                self.qp.f[NU * nc + s] = 0.5 * self.soft_linear * sy[j];
            }
        }
        // Soft output rows.
        let mut r = self.m_rate;
        for kk in (0..N).take(self.soft_steps()) {
            for j in 0..NY {
                if self.y_max[j].is_finite() {
                    self.qp.bl[r] = f64::NEG_INFINITY;
                    self.qp.bu[r] = self.y_max[j] - self.y_free[kk][j];
                    r += 1;
                }
                if self.y_min[j].is_finite() {
                    self.qp.bl[r] = self.y_min[j] - self.y_free[kk][j];
                    self.qp.bu[r] = f64::INFINITY;
                    r += 1;
                }
            }
        }
    }

    /// Steps that carry soft output rows: the horizon, or none without bounded outputs
    /// (so that their loops do not test every step's bounds for nothing).
    fn soft_steps(&self) -> usize {
        if self.ns > 0 {
            self.horizon
        } else {
            0
        }
    }

    /// The moves' part of `f` for a held drift `d` without forming the free response:
    /// `F_x x₀ + F_d d − P s_{N}` from the gains of [`Self::build_output_hessian`], plus,
    /// for each step `t` at which the setpoint changes by `Δ_t`, the part of the
    /// column from before `t`: `Σ_{p < t − jj} G_pᵀ Q Δ_t` for a free move `jj < t`
    /// (`S_p` for the held move). A held setpoint costs `O(N_u·NU·NX)`; a sequence
    /// is scanned for changes (`O(N·NY)`), and each change costs `O(N_u·NU·NY)` more.
    fn closed_linear_term(
        &mut self,
        x0: &SVector<f64, NX>,
        d: &SVector<f64, NX>,
        setpoint: &Preview<'_, SVector<f64, NY>, N>,
    ) {
        let (nc, nh) = (self.nc, self.horizon);
        let sy = self.scaling.output;
        let last = setpoint.at(nh - 1).component_div(&sy);
        for r in 0..NU * nc {
            let mut v = 0.0;
            for x in 0..NX {
                v += self.f_state[r][x] * x0[x] + self.f_drift[r][x] * d[x];
            }
            for y in 0..NY {
                v -= self.f_setpoint[r][y] * last[y];
            }
            self.qp.f[r] = v;
        }
        // The setpoint's changes inside the horizon: none when held.
        match setpoint {
            Preview::Held(_) => {}
            Preview::Sequence(_) => self.sequence_setpoint_terms(setpoint),
            Preview::Decaying { goal, from, ratio } => {
                self.decaying_setpoint_terms(&(from - goal).component_div(&sy), *ratio)
            }
        }
    }

    /// The part of [`Self::closed_linear_term`]'s sum over setpoint changes for a
    /// [`Preview::Sequence`]: the sequence scanned for changes, each change `Δ_t`
    /// adding `S_{t−jj−1}ᵀ Q Δ_t` to every free move `jj < t` (`O(N_u·NU·NY)` a change).
    fn sequence_setpoint_terms(&mut self, setpoint: &Preview<'_, SVector<f64, NY>, N>) {
        let (nc, nh) = (self.nc, self.horizon);
        let sy = self.scaling.output;
        let held = nc - 1;
        let mut before = setpoint.at(0).component_div(&sy);
        let mut held_sum = SMatrix::<f64, NY, NU>::zeros();
        for t in 1..nh {
            if t > held {
                held_sum += self.markov_sum[t - held - 1];
            }
            let now = setpoint.at(t).component_div(&sy);
            let change = now - before;
            before = now;
            if change.iter().all(|v| *v == 0.0) {
                continue;
            }
            let qc = self.q * change;
            for jj in 0..t.min(held) {
                let g = self.markov_sum[t - jj - 1].tr_mul(&qc);
                for a in 0..NU {
                    self.qp.f[jj * NU + a] += g[a];
                }
            }
            if t > held {
                let g = held_sum.tr_mul(&qc);
                for a in 0..NU {
                    self.qp.f[held * NU + a] += g[a];
                }
            }
        }
    }

    /// The part of [`Self::closed_linear_term`]'s sum over setpoint changes for a
    /// [`Preview::Decaying`] setpoint, `s_k = g + c ρ^{k+1}` (`c` scaled): its change at
    /// step `t` is `c ρᵗ (ρ − 1)`, so free move `jj` gains
    /// `(ρ − 1) ρ^{jj+1} Σ_{u ≤ N−2−jj} S_uᵀ Q c ρᵘ` and the held move
    /// `(ρ − 1) ρ^{N_u} Σ_{u ≤ N−1−N_u} (Σ_{i ≤ u} S_i)ᵀ Q c ρᵘ`: prefixes of two running
    /// sums, one pass over the horizon (`O(N·NU·NY)`) in place of a term per move and
    /// step.
    fn decaying_setpoint_terms(&mut self, c: &SVector<f64, NY>, rho: f64) {
        let (nc, nh) = (self.nc, self.horizon);
        let held = nc - 1;
        let qc = self.q * c;
        // ρ^{jj+1} for the moves jj ≤ held.
        let mut rho_move = [0.0; NZ];
        let mut power = rho;
        for r in rho_move.iter_mut().take(nc) {
            *r = power;
            power *= rho;
        }
        let (mut free, mut held_part) = (SVector::<f64, NU>::zeros(), SVector::<f64, NU>::zeros());
        let mut held_sum = SMatrix::<f64, NY, NU>::zeros();
        let mut power = 1.0; // ρᵘ
        for u in 0..nh - 1 {
            let s = &self.markov_sum[u];
            held_sum += s;
            for a in 0..NU {
                free[a] += power * dot_from(NY, |k| s[(k, a)] * qc[k]);
                held_part[a] += power * dot_from(NY, |k| held_sum[(k, a)] * qc[k]);
            }
            power *= rho;
            // Free move jj = N − 2 − u closes its sum here.
            let jj = nh - 2 - u;
            if jj < held {
                let gain = (rho - 1.0) * rho_move[jj];
                for a in 0..NU {
                    self.qp.f[jj * NU + a] += gain * free[a];
                }
            }
            // The held move's sum closes at u = N − 1 − N_u.
            if u + 1 + nc == nh {
                let gain = (rho - 1.0) * rho_move[held];
                for a in 0..NU {
                    self.qp.f[held * NU + a] += gain * held_part[a];
                }
            }
        }
    }

    /// The free response's output at step `kk + 1` (scaled) of the last update.
    fn free_output(&self, kk: usize) -> SVector<f64, NY> {
        match &self.free_from {
            None => self.y_free[kk],
            Some((x0, d)) => {
                let mut x = *x0;
                for _ in 0..=kk {
                    x = self.a * x + d;
                }
                self.c * x
            }
        }
    }

    /// The QP as last built and updated.
    pub fn qp(&self) -> &DenseQp<NZ, NM> {
        &self.qp
    }

    /// Prediction horizon in use (`≤ N`).
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// Control horizon `N_u`.
    pub fn control_horizon(&self) -> usize {
        self.nc
    }

    /// Number of slack variables (bounded outputs).
    pub fn slack_count(&self) -> usize {
        self.ns
    }

    /// The physical move `u_k` (`k < N`) encoded in decision vector `z`.
    pub fn input_at(&self, z: &[f64; NZ], k: usize) -> SVector<f64, NU> {
        let jj = k.min(self.nc - 1);
        SVector::from_fn(|a, _| z[jj * NU + a] * self.scaling.input[a])
    }

    /// Clips the first move in `z` into its simple bounds (box ∩ rate window) and
    /// returns it in physical units; non-finite entries go to the nearest finite bound
    /// or, failing that, to `fallback`.
    pub fn clipped_first_move(
        &self,
        z: &[f64; NZ],
        fallback: &SVector<f64, NU>,
    ) -> SVector<f64, NU> {
        SVector::from_fn(|a, _| {
            let (lo, hi) = (self.qp.lb[a], self.qp.ub[a]);
            let mut v = z[a];
            if !v.is_finite() {
                v = fallback[a] / self.scaling.input[a];
            }
            v = v.max(lo).min(hi);
            if !v.is_finite() {
                v = if lo.is_finite() { lo } else { hi };
            }
            v * self.scaling.input[a]
        })
    }

    /// `u` clipped to the input box (physical units).
    pub fn clip_to_box(&self, u: &SVector<f64, NU>) -> SVector<f64, NU> {
        SVector::from_fn(|a, _| {
            let s = self.scaling.input[a];
            u[a].max(self.u_min[a] * s).min(self.u_max[a] * s)
        })
    }

    /// The predicted output `y_k` (`1 ≤ k ≤ N`, physical) for decision vector `z`,
    /// using the free response of the last update.
    pub fn predicted_output(&self, z: &[f64; NZ], k: usize) -> SVector<f64, NY> {
        let kk = k - 1;
        let mut y = self.free_output(kk);
        for jj in 0..self.nc.min(kk + 1) {
            let u = SVector::<f64, NU>::from_fn(|a, _| z[jj * NU + a]);
            y += self.gamma(kk, jj).expect("jj ≤ kk") * u;
        }
        y.component_mul(&self.scaling.output)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::Rng;

    /// `H`'s output part summed block by block over `k`, the definition.
    fn output_hessian_by_blocks<
        const NX: usize,
        const NU: usize,
        const NY: usize,
        const N: usize,
        const NZ: usize,
        const NM: usize,
    >(
        c: &Condensed<NX, NU, NY, N, NZ, NM>,
    ) -> [[f64; NZ]; NZ] {
        let mut h = [[0.0; NZ]; NZ];
        for kk in 0..c.horizon {
            let q = *c.q_at(kk);
            for ii in 0..c.nc.min(kk + 1) {
                let qg = q * c.gamma(kk, ii).unwrap();
                for jj in 0..=ii {
                    let blk = c.gamma(kk, jj).unwrap().transpose() * qg;
                    for a in 0..NU {
                        for b in 0..NU {
                            h[jj * NU + a][ii * NU + b] += blk[(a, b)];
                        }
                    }
                }
            }
        }
        h
    }

    #[test]
    fn the_gramian_pass_gives_the_block_by_block_hessian_and_the_markov_parameters() {
        let mut rng = Rng(7);
        for (horizon, nc) in [(12, 1), (12, 2), (12, 5), (12, 12), (7, 3), (1, 1)] {
            let model = LinearModel::<3, 2, 2> {
                a: SMatrix::from_fn(|_, _| rng.uniform(-0.6, 0.6)),
                b: SMatrix::from_fn(|_, _| rng.uniform(-1.0, 1.0)),
                c: SMatrix::from_fn(|_, _| rng.uniform(-1.0, 1.0)),
            };
            let weights = Weights {
                q: SMatrix::from_fn(|i, j| if i == j { 2.0 } else { 0.3 }),
                q_terminal: Some(SMatrix::from_diagonal_element(7.0)),
                r: SMatrix::from_diagonal_element(0.5),
                r_delta: SMatrix::from_diagonal_element(0.2),
            };
            let scaling = Scaling {
                input: SVector::from([2.0, 0.5]),
                output: SVector::from([3.0, 0.25]),
            };
            let c: Condensed<3, 2, 2, 12, 24, 0> =
                Condensed::new(&model, &weights, &Limits::default(), &scaling, horizon, nc)
                    .unwrap();
            // G_p = C Aᵖ B by powers of A, in solver units.
            let b = SMatrix::<f64, 3, 2>::from_fn(|i, j| model.b[(i, j)] * scaling.input[j]);
            let cy = SMatrix::<f64, 2, 3>::from_fn(|i, j| model.c[(i, j)] / scaling.output[i]);
            let mut power = SMatrix::<f64, 3, 3>::identity();
            let mut sum = SMatrix::<f64, 2, 2>::zeros();
            for p in 0..horizon {
                let g = cy * power * b;
                sum += g;
                assert!(
                    (c.markov[p] - g).amax() <= 1e-14 * g.amax().max(1.0),
                    "G_{p}"
                );
                assert!((c.markov_sum[p] - sum).amax() <= 1e-14 * sum.amax().max(1.0));
                power *= model.a;
            }
            let reference = output_hessian_by_blocks(&c);
            let mut fresh = c.clone();
            for row in fresh.qp.h.iter_mut() {
                row.fill(0.0);
            }
            fresh.build_output_hessian();
            let scale = reference
                .iter()
                .flatten()
                .fold(0.0f64, |m, v| m.max(v.abs()));
            assert!(scale > 0.0);
            for i in 0..2 * nc {
                for j in i..2 * nc {
                    let (got, want) = (fresh.qp.h[i][j], reference[i][j]);
                    assert!(
                        (got - want).abs() <= 1e-13 * scale,
                        "N {horizon}, N_u {nc}, ({i}, {j}): {got} vs {want}"
                    );
                }
            }
        }
    }

    #[test]
    fn the_closed_linear_term_is_the_free_response_weighted_and_summed() {
        let mut rng = Rng(11);
        for (horizon, nc, terminal) in [
            (40, 10, true),
            (40, 10, false),
            (40, 1, true),
            (40, 40, true),
            (17, 4, true),
            (2, 2, false),
            (1, 1, true),
        ] {
            let model = LinearModel::<4, 2, 2> {
                a: SMatrix::from_fn(|i, j| if i == j { 0.97 } else { rng.uniform(-0.2, 0.2) }),
                b: SMatrix::from_fn(|_, _| rng.uniform(-1.0, 1.0)),
                c: SMatrix::from_fn(|_, _| rng.uniform(-1.0, 1.0)),
            };
            let weights = Weights {
                q: SMatrix::from_fn(|i, j| if i == j { 2.0 } else { 0.3 }),
                q_terminal: terminal.then(|| SMatrix::from_diagonal_element(7.0)),
                r: SMatrix::from_diagonal_element(0.5),
                r_delta: SMatrix::from_diagonal_element(0.2),
            };
            let scaling = Scaling {
                input: SVector::from([2.0, 0.5]),
                output: SVector::from([0.25, 3.0]),
            };
            let mut c: Condensed<4, 2, 2, 40, 80, 0> =
                Condensed::new(&model, &weights, &Limits::default(), &scaling, horizon, nc)
                    .unwrap();
            let x0 = SVector::<f64, 4>::from_fn(|_, _| rng.uniform(-1.0, 1.0));
            let d = SVector::<f64, 4>::from_fn(|_, _| rng.uniform(-0.1, 0.1));
            let u_prev = SVector::<f64, 2>::from_fn(|_, _| rng.uniform(-1.0, 1.0));
            let z: [f64; 80] = core::array::from_fn(|_| rng.uniform(-1.0, 1.0));
            let (jump1, jump2) = (horizon / 3, horizon - 1);
            let level = 0.3 * SVector::<f64, 2>::new(1.0, -0.7);
            let constant = [level; 40];
            let steps: [SVector<f64, 2>; 40] = core::array::from_fn(|k| {
                let level = (k >= jump1) as usize as f64 + 2.0 * (k >= jump2) as usize as f64;
                SVector::<f64, 2>::new(0.3 - 0.4 * level, 0.1 * level)
            });
            let sine: [SVector<f64, 2>; 40] =
                core::array::from_fn(|k| SVector::<f64, 2>::new((0.3 * k as f64).sin(), 0.2));
            // A first-order approach to a goal, and the same values as a sequence.
            let (goal, from) = (
                SVector::<f64, 2>::new(0.4, -0.2),
                SVector::<f64, 2>::new(-0.1, 0.3),
            );
            let decaying = |ratio: f64| Preview::Decaying { goal, from, ratio };
            let decay_values: [SVector<f64, 2>; 40] =
                core::array::from_fn(|k| goal + (from - goal) * 0.93f64.powi(k as i32 + 1));
            // Held, and the same values as a sequence; in steps; a sine; decaying (a
            // fast, a slow and a growing one, and one given as its values).
            let setpoints = [
                Preview::Held(level),
                Preview::Sequence(&constant),
                Preview::Sequence(&steps),
                Preview::Sequence(&sine),
                decaying(0.93),
                decaying(0.2),
                decaying(0.999),
                decaying(1.01),
                Preview::Sequence(&decay_values),
            ];
            for (case, sp) in setpoints.iter().enumerate() {
                c.update(&x0, &u_prev, sp, &Preview::Held(d));
                assert!(c.free_from.is_some());
                let closed_f = c.qp.f;
                let closed_y: [SVector<f64, 2>; 40] =
                    core::array::from_fn(|k| c.predicted_output(&z, k.min(horizon - 1) + 1));
                let ds = [d; 40];
                c.update(&x0, &u_prev, sp, &Preview::Sequence(&ds));
                assert!(c.free_from.is_none());
                let scale = c.qp.f.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                assert!(scale > 0.0);
                for (i, (a, b)) in closed_f.iter().zip(&c.qp.f).enumerate() {
                    assert!(
                        (a - b).abs() <= 1e-12 * scale,
                        "N {horizon}, N_u {nc}, setpoint {case}, f[{i}]: {a} vs {b}"
                    );
                }
                for (k, y) in closed_y.iter().enumerate() {
                    let want = c.predicted_output(&z, k.min(horizon - 1) + 1);
                    assert!((y - want).amax() <= 1e-12 * want.amax().max(1.0), "y_{k}");
                }
            }
        }
    }
}
