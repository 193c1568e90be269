//! MRAC regressors Φ (paper A Eq 13–14), built from a model's affine form.
//!
//! A regressor maps the controller's model at the current state — the state-dependent
//! affine form `ẋ = A(x) x + B u + d` of paper A Eq 1, as
//! [`softctl_plant::ContinuousAffine`] — to a `J × L` matrix whose column `l` is the
//! regressor of the `l`-th adapted joint. [`crate::mrac::Mrac`] takes that matrix.
//!
//! Any `Fn(&ContinuousAffine<NX, NU>, &SVector<f64, NX>) -> SMatrix<f64, J, L>` is a
//! regressor, so a new one is a closure or a function; the two of the paper ship as
//! [`GrubRegressor`] and [`KingLouieRegressor`].
//!
//! Notation: `a_{m,n}` is row `m`, column `n` of `A` counted from 1 as the paper does
//! (so `a_{m,n} = model.a[(m − 1, n − 1)]`), and the gravity term is read from `d`, which
//! holds `M⁻¹G` in the q̈ rows with the sign that makes the equation true.
//!
//! ```
//! use nalgebra::{SMatrix, SVector};
//! use softctl_adapt::regressor::Regressor;
//! use softctl_plant::ContinuousAffine;
//! // Φ = [q, 1] for a one-state model ẋ = a x + b u + d.
//! let phi = |_m: &ContinuousAffine<1, 1>, x: &SVector<f64, 1>| SMatrix::<f64, 2, 1>::new(x[0], 1.0);
//! let model = ContinuousAffine { a: SMatrix::identity(), b: SMatrix::identity(), d: SVector::zeros() };
//! assert_eq!(phi.regressor(&model, &SVector::from([0.5])), SMatrix::<f64, 2, 1>::new(0.5, 1.0));
//! ```

use nalgebra::{SMatrix, SVector};
use softctl_plant::ContinuousAffine;

/// A regressor: the model at the current state to one column of Φ per adapted joint.
pub trait Regressor<const NX: usize, const NU: usize, const J: usize, const L: usize> {
    /// Φ at state `x` with the model `model` (evaluated at the same state).
    fn regressor(
        &self,
        model: &ContinuousAffine<NX, NU>,
        x: &SVector<f64, NX>,
    ) -> SMatrix<f64, J, L>;
}

impl<F, const NX: usize, const NU: usize, const J: usize, const L: usize> Regressor<NX, NU, J, L>
    for F
where
    F: Fn(&ContinuousAffine<NX, NU>, &SVector<f64, NX>) -> SMatrix<f64, J, L>,
{
    fn regressor(
        &self,
        model: &ContinuousAffine<NX, NU>,
        x: &SVector<f64, NX>,
    ) -> SMatrix<f64, J, L> {
        self(model, x)
    }
}

/// Paper A Eq 13, the Grub (state `[q̇, q, p⁺, p⁻]`, one joint, six parameters):
///
/// ```text
/// Φ = [a₁₁ q̇, a₁₂ q, a₁₃ p⁺, a₁₄ p⁻, I⁻¹G, 1]ᵀ
/// ```
///
/// `I⁻¹G` is `d[0]`, the gravity term of the q̈ row. The last entry is printed "I" in
/// the paper; as a regressor entry that multiplies its own θ it can only be a constant,
/// so it is read as a bias term, `1` (REFERENCE.md's reading). Since B has no q̈ row, the
/// first five entries add up to the model's q̈ at the current state:
/// `Σ_{j≤5} Φ_j = (A x + d)[0]`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct GrubRegressor;

/// Number of Grub parameters (Eq 13).
pub const GRUB_PARAMS: usize = 6;

impl Regressor<4, 2, GRUB_PARAMS, 1> for GrubRegressor {
    fn regressor(
        &self,
        model: &ContinuousAffine<4, 2>,
        x: &SVector<f64, 4>,
    ) -> SMatrix<f64, GRUB_PARAMS, 1> {
        grub(model, x)
    }
}

/// Eq 13 as a function (see [`GrubRegressor`]).
pub fn grub(model: &ContinuousAffine<4, 2>, x: &SVector<f64, 4>) -> SMatrix<f64, GRUB_PARAMS, 1> {
    let a = |m: usize, n: usize| model.a[(m - 1, n - 1)];
    SMatrix::<f64, GRUB_PARAMS, 1>::from_column_slice(&[
        a(1, 1) * x[0],
        a(1, 2) * x[1],
        a(1, 3) * x[2],
        a(1, 4) * x[3],
        model.d[0],
        1.0,
    ])
}

/// Paper A Eq 14, King Louie (16 states in blocks `[q̇₁…₄, q₁…₄, p⁺₁…₄, p⁻₁…₄]`, links
/// 2–4 adapted, ten parameters each). Column `j` is link `j + 1`'s:
///
/// ```text
///          link 2        link 3          link 4
///        [ a₂,₆ q₂      a₁,₅ q₁         a₁,₅ q₁   ]
///        [ g₂           a₁,₉ p⁺₁        a₁,₉ p⁺₁  ]
///        [ 0            a₃,₇ q₃         a₃,₇ q₃   ]
///        [ 0            a₃,₁₁ p⁺₃       a₃,₁₁ p⁺₃ ]
///  Φ  =  [ 0            a₃,₁₅ p⁻₃       a₃,₁₅ p⁻₃ ]
///        [ 0            a₄,₈ q₄         a₄,₈ q₄   ]
///        [ 0            a₄,₁₂ p⁺₄       a₄,₁₂ p⁺₄ ]
///        [ 0            a₄,₁₆ p⁻₄       a₄,₁₆ p⁻₄ ]
///        [ 0            g₂              g₂        ]
///        [ 0            g₃              g₃        ]
/// ```
///
/// `g_i` is the `i`-th entry of `M⁻¹G`, i.e. `d[i − 1]`. The matrix is reproduced
/// exactly as printed, oddities included: columns 2 and 3 are identical (the paper says
/// so); both use link 1's terms `a₁,₅ q₁` and `a₁,₉ p⁺₁` although link 1 is not
/// controlled, both carry `g₂, g₃` and neither `g₄`; and link 2's column has only two
/// nonzero entries (the paper: "fewer dynamic parameters were adapted for Link 2").
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct KingLouieRegressor;

/// Number of King Louie parameters per link (Eq 14).
pub const KING_LOUIE_PARAMS: usize = 10;
/// Number of adapted King Louie links (2, 3 and 4).
pub const KING_LOUIE_LINKS: usize = 3;

impl Regressor<16, 8, KING_LOUIE_PARAMS, KING_LOUIE_LINKS> for KingLouieRegressor {
    fn regressor(
        &self,
        model: &ContinuousAffine<16, 8>,
        x: &SVector<f64, 16>,
    ) -> SMatrix<f64, KING_LOUIE_PARAMS, KING_LOUIE_LINKS> {
        king_louie(model, x)
    }
}

/// Eq 14 as a function (see [`KingLouieRegressor`]).
pub fn king_louie(
    model: &ContinuousAffine<16, 8>,
    x: &SVector<f64, 16>,
) -> SMatrix<f64, KING_LOUIE_PARAMS, KING_LOUIE_LINKS> {
    let a = |m: usize, n: usize| model.a[(m - 1, n - 1)];
    // 1-based state names of Eq 2: q_i = x_{4+i}, p⁺_i = x_{8+i}, p⁻_i = x_{12+i}.
    let q = |i: usize| x[4 + i - 1];
    let pp = |i: usize| x[8 + i - 1];
    let pm = |i: usize| x[12 + i - 1];
    let g = |i: usize| model.d[i - 1];
    let shared = [
        a(1, 5) * q(1),
        a(1, 9) * pp(1),
        a(3, 7) * q(3),
        a(3, 11) * pp(3),
        a(3, 15) * pm(3),
        a(4, 8) * q(4),
        a(4, 12) * pp(4),
        a(4, 16) * pm(4),
        g(2),
        g(3),
    ];
    let mut phi = SMatrix::<f64, KING_LOUIE_PARAMS, KING_LOUIE_LINKS>::zeros();
    phi[(0, 0)] = a(2, 6) * q(2);
    phi[(1, 0)] = g(2);
    for (r, v) in shared.iter().enumerate() {
        phi[(r, 1)] = *v;
        phi[(r, 2)] = *v;
    }
    phi
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Vector2, Vector4};
    use softctl_plant::grub::Grub;
    use softctl_plant::king_louie::KingLouie;
    use softctl_plant::Plant;

    /// `a_{m,n} = 100 m + n` (1-based) so every product names the entry it used;
    /// `d_i = −i`; `x_n = 1 + n/100`.
    fn coded<const N: usize, const U: usize>() -> (ContinuousAffine<N, U>, SVector<f64, N>) {
        let a = SMatrix::<f64, N, N>::from_fn(|r, c| (100 * (r + 1) + (c + 1)) as f64);
        let d = SVector::<f64, N>::from_fn(|r, _| -((r + 1) as f64));
        let x = SVector::<f64, N>::from_fn(|r, _| 1.0 + (r + 1) as f64 / 100.0);
        (
            ContinuousAffine {
                a,
                b: SMatrix::zeros(),
                d,
            },
            x,
        )
    }

    fn xs(n: usize) -> f64 {
        1.0 + n as f64 / 100.0
    }

    #[test]
    fn grub_regressor_picks_eq_13_entries() {
        let (m, x) = coded::<4, 2>();
        let phi = GrubRegressor.regressor(&m, &x);
        let expected = [
            101.0 * xs(1),
            102.0 * xs(2),
            103.0 * xs(3),
            104.0 * xs(4),
            -1.0,
            1.0,
        ];
        for (j, e) in expected.iter().enumerate() {
            assert_eq!(phi[j], *e, "entry {j}");
        }
    }

    #[test]
    fn grub_regressor_sums_to_the_models_acceleration() {
        let g = Grub::default();
        let x = Vector4::new(0.2, 0.3, 40_000.0, 15_000.0);
        let m = g.paper_form(&x);
        let phi = grub(&m, &x);
        let qdd = g.derivative(0.0, &x, &Vector2::new(40_000.0, 15_000.0))[0];
        let sum: f64 = (0..5).map(|j| phi[j]).sum();
        assert!(
            (sum - qdd).abs() < 1e-9 * qdd.abs().max(1.0),
            "{sum} vs {qdd}"
        );
        assert!((phi[4] - g.gravity_torque(0.3) / g.inertia()).abs() < 1e-12);
    }

    #[test]
    fn king_louie_regressor_reproduces_eq_14() {
        let (m, x) = coded::<16, 8>();
        let phi = KingLouieRegressor.regressor(&m, &x);
        let col1 = [206.0 * xs(6), -2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let col23 = [
            105.0 * xs(5),
            109.0 * xs(9),
            307.0 * xs(7),
            311.0 * xs(11),
            315.0 * xs(15),
            408.0 * xs(8),
            412.0 * xs(12),
            416.0 * xs(16),
            -2.0,
            -3.0,
        ];
        for r in 0..10 {
            assert_eq!(phi[(r, 0)], col1[r], "row {r} col 1");
            assert_eq!(phi[(r, 1)], col23[r], "row {r} col 2");
            assert_eq!(phi[(r, 2)], col23[r], "row {r} col 3");
        }
    }

    #[test]
    fn king_louie_regressor_on_the_arm_model_is_finite_and_uses_its_gravity() {
        let mut arm = KingLouie::default();
        arm.set_payload(1.36);
        let mut x = SVector::<f64, 16>::zeros();
        for i in 0..4 {
            x[4 + i] = 0.1 * (i as f64 + 1.0);
            x[8 + i] = 30_000.0;
            x[12 + i] = 10_000.0;
        }
        let m = arm.paper_form(&x);
        let phi = king_louie(&m, &x);
        assert!(phi.iter().all(|v| v.is_finite()));
        assert_eq!(phi[(1, 0)], m.d[1]);
        assert_eq!(phi[(9, 2)], m.d[2]);
        assert!(m.d[1] != 0.0);
    }
}
