//! The Grub: paper A's single inflatable joint, an inverted pendulum.
//!
//! `q = 0` is upright; gravity pulls the link away from upright. State
//! `x = [q̇, q, p⁺, p⁻]`, input `u = [p⁺_des, p⁻_des]` (Pa gauge), measurement
//! `y = [q, p⁺, p⁻]` (link IMU and chamber pressure sensors).
//!
//! ```text
//! I q̈ = K_γ⁺ p⁺ − K_γ⁻ p⁻ − K_d q̇ − K_p q + G(q) + τ_stop(q, q̇)      (Eq 1, 4)
//! G(q) = (m_link l_c + m_payload l) g sin q                           (gravity torque)
//! I    = I_link + m_payload l²                                        (point payload)
//! ṗ± = −α± p± + β± clip(p±_des)                                      (Eq 4, 5)
//! ```
//!
//! `G` is the torque gravity exerts (positive away from upright), so Eq 1 reads
//! `ẋ = A x + B u + M⁻¹G` with the plus sign the paper prints. `τ_stop` is a stiff
//! spring–damper beyond the joint limit (assumed: the hardware has a physical range,
//! ±120° as on King Louie; without it a fallen pendulum would swing through the table).
//!
//! The Grub's own numbers are not public (REFERENCE.md). The paper gives only
//! "inertia ≈ 0.1 kg·m² with a 3 lb tip mass"; the link and joint values below are
//! chosen to meet that and are marked as assumptions.

use crate::dynamics::{Measured, Plant};
use crate::joint::AntagonisticJoint;
use crate::linearize::ContinuousAffine;
use crate::units::{deg_to_rad, KG_PER_LB, STANDARD_GRAVITY};
use nalgebra::{SMatrix, SVector, Vector3, Vector4};

/// Physical parameters of the Grub.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GrubParams {
    /// Link mass, kg. Assumed 0.35 kg: an inflated fabric link of ≈0.26 m.
    pub link_mass: f64,
    /// Distance from the joint to the link's centre of mass, m. Assumed l/2.
    pub link_com: f64,
    /// Link inertia about the joint, kg·m². Assumed a uniform rod, `m l² / 3`.
    pub link_inertia: f64,
    /// Distance from the joint to the tip where the payload hangs, m. Assumed 0.26 m,
    /// which with a 3 lb tip mass gives the paper's I ≈ 0.1 kg·m².
    pub tip_distance: f64,
    /// Tip payload, kg (paper A: 0–3 lb).
    pub payload: f64,
    /// The joint's chambers, stiffness and damping.
    pub joint: AntagonisticJoint,
    /// Gravity, m/s².
    pub gravity: f64,
    /// Joint range ±limit, rad, beyond which a stiff end stop acts.
    pub limit: f64,
    /// End-stop stiffness, N·m/rad (assumed: stiff against the joint, soft enough for
    /// RK4 at 1 kHz).
    pub stop_stiffness: f64,
    /// End-stop damping, N·m·s/rad (assumed).
    pub stop_damping: f64,
}

/// The paper's tip mass: 3 lb.
pub const PAPER_PAYLOAD_KG: f64 = 3.0 * KG_PER_LB;

impl Default for GrubParams {
    /// The Grub of paper A's experiment: 3 lb at the tip.
    fn default() -> Self {
        let link_mass = 0.35;
        let l = 0.26;
        GrubParams {
            link_mass,
            link_com: l / 2.0,
            link_inertia: link_mass * l * l / 3.0,
            tip_distance: l,
            payload: PAPER_PAYLOAD_KG,
            joint: AntagonisticJoint {
                // Assumed: same maker (Pneubotics) and construction as King Louie, so
                // its public torque constants, damping and joint-4 pressure loop.
                // Stiffness assumed 2 N·m/rad, below the loaded gravity gradient
                // (≈3.9 N·m/rad): the paper's Fig. 3 shows gravity driving the loaded
                // link to extreme overshoot about upright, which a stiffer joint would
                // not allow.
                stiffness: 2.0,
                ..AntagonisticJoint::king_louie(3)
            },
            gravity: STANDARD_GRAVITY,
            limit: deg_to_rad(120.0),
            stop_stiffness: 200.0,
            stop_damping: 5.0,
        }
    }
}

/// The Grub plant (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Grub {
    /// Its parameters; change `payload` freely between steps.
    pub params: GrubParams,
}

impl Default for Grub {
    fn default() -> Self {
        Grub::new(GrubParams::default())
    }
}

impl Grub {
    /// A Grub with the given parameters.
    pub fn new(params: GrubParams) -> Self {
        Grub { params }
    }

    /// Rotational inertia about the joint with the current payload, kg·m².
    pub fn inertia(&self) -> f64 {
        let p = &self.params;
        p.link_inertia + p.payload * p.tip_distance * p.tip_distance
    }

    /// Gravity torque `G(q)`, N·m, positive away from upright.
    pub fn gravity_torque(&self, q: f64) -> f64 {
        let p = &self.params;
        (p.link_mass * p.link_com + p.payload * p.tip_distance) * p.gravity * libm::sin(q)
    }

    /// End-stop torque beyond ±limit.
    pub fn stop_torque(&self, q: f64, qd: f64) -> f64 {
        let p = &self.params;
        let over = if q > p.limit {
            q - p.limit
        } else if q < -p.limit {
            q + p.limit
        } else {
            return 0.0;
        };
        -p.stop_stiffness * over - p.stop_damping * qd
    }

    /// Paper A's Eq 1 form at state `x`: `ẋ = A x + B u + M⁻¹G` (exact inside the
    /// joint range and the pressure limits; `d` holds `M⁻¹G` in the q̈ row).
    pub fn paper_form(&self, x: &SVector<f64, 4>) -> ContinuousAffine<4, 2> {
        let j = &self.params.joint;
        let i = self.inertia();
        #[rustfmt::skip]
        let a = SMatrix::<f64, 4, 4>::new(
            -j.damping / i, -j.stiffness / i, j.gamma_plus() / i, -j.gamma_minus() / i,
            1.0, 0.0, 0.0, 0.0,
            0.0, 0.0, -j.alpha_plus, 0.0,
            0.0, 0.0, 0.0, -j.alpha_minus,
        );
        #[rustfmt::skip]
        let b = SMatrix::<f64, 4, 2>::new(
            0.0, 0.0,
            0.0, 0.0,
            j.beta_plus, 0.0,
            0.0, j.beta_minus,
        );
        let d = Vector4::new(self.gravity_torque(x[1]) / i, 0.0, 0.0, 0.0);
        ContinuousAffine { a, b, d }
    }
}

impl Plant<4, 2> for Grub {
    // Inlined into RK4's four stages: no calls, and the compiler can share between them
    // what does not depend on the state (the torque constants from per-psi, the
    // inertia). The Grub's sweeps run 17 % faster (the same numbers).
    #[inline]
    fn derivative(&self, _t: f64, x: &SVector<f64, 4>, u: &SVector<f64, 2>) -> SVector<f64, 4> {
        let j = &self.params.joint;
        let (qd, q, pp, pm) = (x[0], x[1], x[2], x[3]);
        let torque = j.chamber_torque(pp, pm)
            + j.passive_torque(q, qd)
            + self.gravity_torque(q)
            + self.stop_torque(q, qd);
        let (dpp, dpm) = j.pressure_rates((pp, pm), (u[0], u[1]));
        Vector4::new(torque / self.inertia(), qd, dpp, dpm)
    }

    fn saturate(&self, u: &SVector<f64, 2>) -> SVector<f64, 2> {
        let j = &self.params.joint;
        SVector::from([j.clip_pressure(u[0]), j.clip_pressure(u[1])])
    }
}

/// The Grub's sensors: the link IMU's angle and the two chambers' pressure sensors
/// (paper A, Section II), `y = [q, p⁺, p⁻]`.
impl Measured<4, 3> for Grub {
    fn measure(&self, x: &SVector<f64, 4>) -> SVector<f64, 3> {
        Vector3::new(x[1], x[2], x[3])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::units::PA_PER_PSI;
    use crate::{linearize, simulate_hold};
    use nalgebra::Vector2;

    #[test]
    fn inertia_with_three_pounds_is_about_a_tenth() {
        let g = Grub::default();
        assert!((g.inertia() - 0.1).abs() < 0.005, "I = {}", g.inertia());
    }

    #[test]
    fn with_no_pressure_difference_it_falls_away_from_upright() {
        let g = Grub::default();
        let p = 5.0 * PA_PER_PSI;
        // Equal commands; start at the chambers' steady pressures so their torque is
        // the constant (γ⁺ − γ⁻)p offset, then cancel that offset in the commands so
        // the net chamber torque is zero.
        let gp = g.params.joint.gamma_plus();
        let gm = g.params.joint.gamma_minus();
        let pm = p * gp / gm;
        let u = Vector2::new(p, pm);
        let (ssp, ssm) = g.params.joint.steady_pressures((p, pm));
        assert!(g.params.joint.chamber_torque(ssp, ssm).abs() < 1e-6);
        for &q0 in &[0.02, -0.02] {
            let x0 = Vector4::new(0.0, q0, ssp, ssm);
            let x = simulate_hold(&g, 0.0, &x0, &u, 2.0, 2000);
            assert!(
                x[1].abs() > 10.0 * q0.abs(),
                "from {q0} it reached {}",
                x[1]
            );
            assert_eq!(x[1].signum(), q0.signum(), "it fell the wrong way");
        }
    }

    #[test]
    fn more_plus_pressure_gives_positive_torque_and_motion() {
        let g = Grub::default();
        let x0 = Vector4::new(0.0, 0.0, 8.0 * PA_PER_PSI, 4.0 * PA_PER_PSI);
        let xd = g.derivative(0.0, &x0, &Vector2::new(8.0 * PA_PER_PSI, 4.0 * PA_PER_PSI));
        assert!(xd[0] > 0.0);
        let x0 = Vector4::new(0.0, 0.0, 4.0 * PA_PER_PSI, 8.0 * PA_PER_PSI);
        let xd = g.derivative(0.0, &x0, &Vector2::zeros());
        assert!(xd[0] < 0.0);
    }

    #[test]
    fn paper_form_equals_the_truth_model_inside_the_limits() {
        let g = Grub::default();
        let x = Vector4::new(0.3, -0.4, 6.0 * PA_PER_PSI, 2.0 * PA_PER_PSI);
        let u = Vector2::new(9.0 * PA_PER_PSI, 1.0 * PA_PER_PSI);
        let f = g.derivative(0.0, &x, &u);
        let pf = g.paper_form(&x).eval(&x, &u);
        assert!((f - pf).abs().max() < 1e-9 * f.abs().max());
        // The Taylor model's A differs from the paper's A(x) only by G's slope.
        let lin = linearize(&g, 0.0, &x, &u);
        let slope = (g.params.link_mass * g.params.link_com
            + g.params.payload * g.params.tip_distance)
            * g.params.gravity
            * (-0.4f64).cos()
            / g.inertia();
        assert!((lin.a[(0, 1)] - (g.paper_form(&x).a[(0, 1)] + slope)).abs() < 1e-5);
    }

    #[test]
    fn unpressurised_loaded_link_settles_where_stiffness_balances_gravity() {
        let g = Grub::default();
        let x = simulate_hold(
            &g,
            0.0,
            &Vector4::new(0.0, 0.05, 0.0, 0.0),
            &Vector2::zeros(),
            30.0,
            30_000,
        );
        // Equilibrium K_p q = G(q), found by bisection on (0.5, limit).
        let f = |q: f64| g.gravity_torque(q) - g.params.joint.stiffness * q;
        let (mut lo, mut hi) = (0.5, g.params.limit);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if f(mid) > 0.0 {
                lo = mid
            } else {
                hi = mid
            }
        }
        assert!((x[1] - lo).abs() < 1e-4, "settled at {} not {}", x[1], lo);
        assert!(x[0].abs() < 1e-4);
    }

    #[test]
    fn end_stop_holds_a_heavy_link_near_the_limit() {
        let mut g = Grub::default();
        g.params.payload = 5.0;
        let x = simulate_hold(
            &g,
            0.0,
            &Vector4::new(0.0, 0.05, 0.0, 0.0),
            &Vector2::zeros(),
            20.0,
            20_000,
        );
        assert!(
            x[1] > g.params.limit && x[1] < g.params.limit + 0.1,
            "q = {}",
            x[1]
        );
    }
}
