//! One antagonistic pneumatic joint (paper A Eq 1–5).
//!
//! Two chambers drive a rotary joint in opposite directions. Each chamber's pressure
//! follows its commanded pressure through the inner pressure loop as a first-order lag
//! (Eq 1–5's pressure rows),
//!
//! ```text
//! ṗ⁺ = K_α⁺ p⁺ + K_β⁺ p⁺_des,   ṗ⁻ = K_α⁻ p⁻ + K_β⁻ p⁻_des,   K_α < 0,
//! ```
//!
//! the commanded pressure is clipped to the valve's range, and the chambers exert the
//! torque `K_γ⁺ p⁺ − K_γ⁻ p⁻` against the joint's stiffness `K_p q` and damping
//! `K_d q̇`. Here `K_α = −alpha` so the stored rates are positive.
//!
//! The torque constants come from a public source in N·m per psig, so they are stored
//! per psi (the unit in the field's name) and converted at use; pressures themselves are
//! in pascals gauge everywhere.

use crate::units::PA_PER_PSI;

/// Parameters of one antagonistic joint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AntagonisticJoint {
    /// K_γ⁺: torque per unit of p⁺, N·m/psi.
    pub torque_per_psi_plus: f64,
    /// K_γ⁻: torque per unit of p⁻, N·m/psi (the torque it makes is negative).
    pub torque_per_psi_minus: f64,
    /// −K_α⁺: pressure-loop rate of the + chamber, 1/s.
    pub alpha_plus: f64,
    /// −K_α⁻: pressure-loop rate of the − chamber, 1/s.
    pub alpha_minus: f64,
    /// K_β⁺: gain from the commanded + pressure, 1/s.
    pub beta_plus: f64,
    /// K_β⁻: gain from the commanded − pressure, 1/s.
    pub beta_minus: f64,
    /// K_p: joint stiffness, N·m/rad.
    pub stiffness: f64,
    /// K_d: joint damping, N·m·s/rad.
    pub damping: f64,
    /// Coulomb friction of the joint, N·m, smoothed over [`FRICTION_SMOOTHING`]
    /// (`−F tanh(q̇ / v_s)`); 0 in every model (paper A's Eq 1 has none).
    pub friction: f64,
    /// Lowest commandable chamber pressure, Pa gauge.
    pub p_min: f64,
    /// Highest commandable chamber pressure, Pa gauge.
    pub p_max: f64,
}

/// A joint's chamber torque constants `(K_γ⁺, K_γ⁻)` in N·m/Pa
/// ([`AntagonisticJoint::chamber_gains`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChamberGains {
    /// K_γ⁺, N·m/Pa.
    pub plus: f64,
    /// K_γ⁻, N·m/Pa.
    pub minus: f64,
}

impl ChamberGains {
    /// Chamber torque `K_γ⁺ p⁺ − K_γ⁻ p⁻`, N·m, for pressures in Pa.
    #[inline]
    pub fn torque(&self, p_plus: f64, p_minus: f64) -> f64 {
        self.plus * p_plus - self.minus * p_minus
    }
}

/// Joint speed over which Coulomb friction reaches 76 % (tanh 1) of its value, rad/s
/// (assumed: smooth enough that RK4 at 1 kHz stays stable on the lightest link, King
/// Louie's link 4 with 3 mN·m² of inertia; a fabric joint's friction is soft anyway).
pub const FRICTION_SMOOTHING: f64 = 0.2;

/// Chamber pressure range of the paper's hardware: 0–20 psig (paper A, Section II
/// hardware facts).
pub const PAPER_P_MAX_PA: f64 = 20.0 * PA_PER_PSI;

/// Public King Louie torque constant of the + chamber, N·m/psi (REFERENCE.md,
/// "Public joint values": γ⁺ = 1.3512).
pub const KL_TORQUE_PER_PSI_PLUS: f64 = 1.3512;
/// Public King Louie torque constant of the − chamber, N·m/psi (γ⁻ = 0.9465).
pub const KL_TORQUE_PER_PSI_MINUS: f64 = 0.9465;
/// Public King Louie joint stiffness, N·m/rad (K_p = 12.2844).
pub const KL_STIFFNESS: f64 = 12.2844;
/// Public King Louie joint damping, N·m·s/rad (K_d = 1.229).
pub const KL_DAMPING: f64 = 1.229;
/// Public King Louie pressure-loop rates α for joints 1–4, 1/s.
pub const KL_ALPHA: [f64; 4] = [1.2023, 1.3066, 2.8084, 3.5161];
/// Public King Louie pressure-loop input gains β for joints 1–4, 1/s.
pub const KL_BETA: [f64; 4] = [1.2015, 1.3183, 2.8043, 3.5069];

impl AntagonisticJoint {
    /// King Louie's joint `index` (0-based, joints 1–4) with the public values; both
    /// chambers share the same α and β (the public source gives one pair per joint).
    pub fn king_louie(index: usize) -> Self {
        AntagonisticJoint {
            torque_per_psi_plus: KL_TORQUE_PER_PSI_PLUS,
            torque_per_psi_minus: KL_TORQUE_PER_PSI_MINUS,
            alpha_plus: KL_ALPHA[index],
            alpha_minus: KL_ALPHA[index],
            beta_plus: KL_BETA[index],
            beta_minus: KL_BETA[index],
            stiffness: KL_STIFFNESS,
            damping: KL_DAMPING,
            friction: 0.0,
            p_min: 0.0,
            p_max: PAPER_P_MAX_PA,
        }
    }

    /// K_γ⁺ in N·m/Pa.
    pub fn gamma_plus(&self) -> f64 {
        self.torque_per_psi_plus / PA_PER_PSI
    }

    /// K_γ⁻ in N·m/Pa.
    pub fn gamma_minus(&self) -> f64 {
        self.torque_per_psi_minus / PA_PER_PSI
    }

    /// Chamber torque `K_γ⁺ p⁺ − K_γ⁻ p⁻`, N·m, for pressures in Pa.
    pub fn chamber_torque(&self, p_plus: f64, p_minus: f64) -> f64 {
        self.chamber_gains().torque(p_plus, p_minus)
    }

    /// The torque constants in N·m/Pa, converted from the per-psi values (a caller
    /// that evaluates the torque often keeps them rather than dividing each time).
    pub fn chamber_gains(&self) -> ChamberGains {
        ChamberGains {
            plus: self.gamma_plus(),
            minus: self.gamma_minus(),
        }
    }

    /// Passive torque of the joint's stiffness, damping and friction,
    /// `−K_p q − K_d q̇ − F tanh(q̇ / v_s)`.
    pub fn passive_torque(&self, q: f64, qd: f64) -> f64 {
        let friction = if self.friction == 0.0 {
            0.0
        } else {
            self.friction * crate::tanh::tanh(qd / FRICTION_SMOOTHING)
        };
        -self.stiffness * q - self.damping * qd - friction
    }

    /// The commanded pressure the valve can realise.
    pub fn clip_pressure(&self, p_des: f64) -> f64 {
        if p_des.is_nan() {
            // A NaN command never reaches the chamber: the valve holds atmosphere.
            return self.p_min.max(0.0).min(self.p_max);
        }
        p_des.clamp(self.p_min, self.p_max)
    }

    /// `(ṗ⁺, ṗ⁻)` for chamber pressures `p` and commands `p_des` (clipped), Pa/s.
    pub fn pressure_rates(&self, p: (f64, f64), p_des: (f64, f64)) -> (f64, f64) {
        (
            -self.alpha_plus * p.0 + self.beta_plus * self.clip_pressure(p_des.0),
            -self.alpha_minus * p.1 + self.beta_minus * self.clip_pressure(p_des.1),
        )
    }

    /// Steady chamber pressures for commands `p_des`: `β/α · p_des` (≈ `p_des`).
    pub fn steady_pressures(&self, p_des: (f64, f64)) -> (f64, f64) {
        (
            self.beta_plus / self.alpha_plus * self.clip_pressure(p_des.0),
            self.beta_minus / self.alpha_minus * self.clip_pressure(p_des.1),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn torque_signs_and_units() {
        let j = AntagonisticJoint::king_louie(1);
        // 10 psi in the + chamber alone: 13.512 N·m.
        let t = j.chamber_torque(10.0 * PA_PER_PSI, 0.0);
        assert!((t - 13.512).abs() < 1e-12);
        assert!(j.chamber_torque(0.0, 10.0 * PA_PER_PSI) < 0.0);
        assert!(j.chamber_torque(5.0 * PA_PER_PSI, 5.0 * PA_PER_PSI) > 0.0); // γ⁺ > γ⁻
    }

    #[test]
    fn commands_are_clipped_to_the_valve_range() {
        let j = AntagonisticJoint::king_louie(0);
        assert_eq!(j.clip_pressure(1e9), PAPER_P_MAX_PA);
        assert_eq!(j.clip_pressure(-5.0), 0.0);
        assert_eq!(j.clip_pressure(f64::NAN), 0.0);
        let (dp, _) = j.pressure_rates((0.0, 0.0), (1e9, 0.0));
        assert!((dp - KL_BETA[0] * PAPER_P_MAX_PA).abs() < 1e-9);
    }
}
