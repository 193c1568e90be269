//! Shared test fixtures: a seeded generator, representative models and an
//! independent cost evaluator.

use crate::problem::{Limits, LinearModel, Scaling, Weights};
use nalgebra::{SMatrix, SVector};
use softctl_plant::{grub::Grub, zoh, DiscreteAffine};

/// A small deterministic generator (SplitMix64).
pub(crate) struct Rng(pub u64);

impl Rng {
    pub(crate) fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [lo, hi).
    pub(crate) fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
    }
}

/// Chamber pressure range, Pa (20 psig).
pub(crate) const P_MAX: f64 = 137_895.0;

/// The Grub's Eq 1 model at `x`, discretised at `dt`.
pub(crate) fn grub_discrete(x: &SVector<f64, 4>, dt: f64) -> DiscreteAffine<4, 2> {
    zoh(&Grub::default().paper_form(x), dt)
}

/// Grub MPC ingredients: output q, box 0…P_MAX, rate `rate` Pa per step.
pub(crate) fn grub_problem(
    rate: f64,
) -> (
    LinearModel<4, 2, 1>,
    Weights<2, 1>,
    Limits<2, 1>,
    SVector<f64, 4>,
) {
    let dis = grub_discrete(&SVector::zeros(), 0.02);
    let c = SMatrix::<f64, 1, 4>::new(0.0, 1.0, 0.0, 0.0);
    let model = LinearModel::from_discrete(&dis, c);
    let weights = Weights {
        q: SMatrix::from_element(100.0),
        q_terminal: Some(SMatrix::from_element(500.0)),
        r: SMatrix::from_diagonal_element(1e-12),
        r_delta: SMatrix::from_diagonal_element(1e-9),
    };
    let limits = Limits {
        u_min: SVector::zeros(),
        u_max: SVector::repeat(P_MAX),
        du_max: SVector::repeat(rate),
        ..Limits::default()
    };
    (model, weights, limits, dis.d)
}

/// kPa in the solver.
pub(crate) fn kpa() -> Scaling<2, 1> {
    Scaling::inputs(1000.0)
}

/// The MPC cost of the input sequence `u` by simulation, with no condensing:
/// `Σ_{k=1..N} (y_k − s_k)ᵀ Q_k (y_k − s_k) + Σ_{k<N} u_kᵀ R u_k + Δu_kᵀ R_Δ Δu_k`.
pub(crate) fn simulated_cost<const NX: usize, const NU: usize, const NY: usize, const N: usize>(
    model: &LinearModel<NX, NU, NY>,
    w: &Weights<NU, NY>,
    x0: &SVector<f64, NX>,
    u_prev: &SVector<f64, NU>,
    s: &[SVector<f64, NY>; N],
    d: &SVector<f64, NX>,
    u: &[SVector<f64, NU>; N],
) -> f64 {
    let mut x = *x0;
    let mut prev = *u_prev;
    let mut j = 0.0;
    for k in 0..N {
        let du = u[k] - prev;
        j += (u[k].transpose() * w.r * u[k])[0] + (du.transpose() * w.r_delta * du)[0];
        prev = u[k];
        x = model.a * x + model.b * u[k] + d;
        let e = model.c * x - s[k];
        let q = if k + 1 == N {
            w.q_terminal.unwrap_or(w.q)
        } else {
            w.q
        };
        j += (e.transpose() * q * e)[0];
    }
    j
}
