//! Paper B's compliant ankle rehabilitation robot (CARR).
//!
//! A footplate turns about a centre `O_m` fixed by a bar linkage and is pulled by four
//! pneumatic artificial muscles (PAMs) from an upper frame.
//!
//! ## Kinematics (paper B Eq 1–4, Table 1)
//! ```text
//! L_i(θ) = ‖ UFP_i − (O_m + R_z(θ_z) R_y(θ_y) R_x(θ_x) MP_i) ‖,   O_m = (0, 0, −H)
//! ```
//! [`CarrGeometry::lengths`] is the inverse kinematics (angles → four lengths);
//! [`CarrGeometry::angles`] the forward kinematics (lengths → `θ_x, θ_y` with `θ_z = 0`,
//! by Gauss–Newton on the four lengths). PAMs 1, 2 (y > 0) are the upper pair, 3, 4
//! the lower; θ_x is driven by upper vs lower, θ_y by left vs right.
//!
//! ## Scaled lengths
//! The paper scales lengths to `[0, 10]` for modelling and control without saying how.
//! [`LengthScale`] maps `[L_min, L_max]` linearly onto `[10, 0]`: 10 is the shortest
//! (most contracted) length. The direction follows from Eq 8 (`ẍ + P₁x + P₂ẋ = P₃U`,
//! all `P > 0` in Table 2): the scaled output rises with the voltage, and a muscle
//! shortens as its pressure rises. The default range is the neutral length ±50 mm
//! (assumed: the muscles' usable stroke is ≈25 % of 400 mm = 100 mm).
//!
//! ## Truth plant
//! State `x = [θ_x, θ_y, ω_x, ω_y, p₁, p₂, p₃, p₄]` (rad, rad/s, Pa gauge), input
//! `u = [V₁, V₂, V₃, V₄]` regulator commands in volts (0–10 V), output `y = [θ_x, θ_y]`
//! from the rotary encoders on the linkage.
//!
//! ```text
//! J θ̈ = −(∂L/∂θ)ᵀ F(p, κ(L)) − K θ − D θ̇ − τ_c tanh(θ̇/ω_s) − m g h (sin θ_x cos θ_y, cos θ_x sin θ_y)
//! ṗ_i = (p_max V_i/10 − p_i)/τ_reg,     κ_i = (L_slack − L_i)/L_nominal
//! ```
//! with `F` the DMSP-20-400N fit ([`crate::muscle`]), clamped at zero (muscles only
//! pull). The gravity term is exact for a footplate whose centre of mass hangs `h`
//! below `O_m`. The inertia is a constant diagonal (assumed: small angles, |θ| ≤ 0.3 rad,
//! so the Euler-angle inertia's variation and gyroscopic terms are neglected).

use crate::dynamics::{Measured, Plant};
use crate::muscle::DmspMuscle;
use crate::units::{PA_PER_BAR, STANDARD_GRAVITY};
use nalgebra::{Matrix2, Matrix3, SMatrix, SVector, Vector2, Vector3};

/// Number of muscles.
pub const MUSCLES: usize = 4;

/// Table 1: upper fixed-platform attachment points UFP_i, m.
pub const UFP: [[f64; 3]; MUSCLES] = [
    [0.2025, 0.140, 0.0],
    [-0.2025, 0.140, 0.0],
    [-0.2025, -0.140, 0.0],
    [0.2025, -0.140, 0.0],
];
/// Table 1: moving-platform attachment points MP_i relative to O_m, m.
pub const MP: [[f64; 3]; MUSCLES] = [
    [0.065, 0.060, -0.120],
    [-0.065, 0.060, -0.120],
    [-0.065, -0.060, -0.120],
    [0.065, -0.060, -0.120],
];
/// Table 1: height H of the rotation centre below the fixed platform, m.
pub const H: f64 = 0.415;

/// The CARR's attachment geometry.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CarrGeometry {
    /// Fixed-platform points, m.
    pub ufp: [Vector3<f64>; MUSCLES],
    /// Moving-platform points relative to O_m, m.
    pub mp: [Vector3<f64>; MUSCLES],
    /// Rotation centre O_m, m.
    pub o_m: Vector3<f64>,
}

impl Default for CarrGeometry {
    /// Table 1.
    fn default() -> Self {
        let v = |p: [f64; 3]| Vector3::new(p[0], p[1], p[2]);
        CarrGeometry {
            ufp: [v(UFP[0]), v(UFP[1]), v(UFP[2]), v(UFP[3])],
            mp: [v(MP[0]), v(MP[1]), v(MP[2]), v(MP[3])],
            o_m: Vector3::new(0.0, 0.0, -H),
        }
    }
}

fn rot_x(a: f64) -> Matrix3<f64> {
    let (s, c) = libm::sincos(a);
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}
fn rot_y(a: f64) -> Matrix3<f64> {
    let (s, c) = libm::sincos(a);
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}
fn rot_z(a: f64) -> Matrix3<f64> {
    let (s, c) = libm::sincos(a);
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}
fn drot_x(a: f64) -> Matrix3<f64> {
    let (s, c) = libm::sincos(a);
    Matrix3::new(0.0, 0.0, 0.0, 0.0, -s, -c, 0.0, c, -s)
}
fn drot_y(a: f64) -> Matrix3<f64> {
    let (s, c) = libm::sincos(a);
    Matrix3::new(-s, 0.0, c, 0.0, 0.0, 0.0, -c, 0.0, -s)
}

/// Largest mismatch between the given lengths and those of the pose found, m, for
/// which forward kinematics calls the lengths reachable (0.1 mm: paper B quotes
/// lengths to 0.01 mm).
pub const REACH_TOLERANCE: f64 = 1e-4;

/// Why the forward kinematics failed.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum KinematicsError {
    /// A length was not finite or not positive.
    InvalidLength,
    /// Gauss–Newton did not converge (lengths inconsistent with any pose).
    NoConvergence,
    /// No pose has these lengths: the best one misses them by `residual` m (largest
    /// of the four), more than [`REACH_TOLERANCE`].
    Unreachable {
        /// The largest length mismatch of the best pose, m.
        residual: f64,
    },
}

impl core::fmt::Display for KinematicsError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            KinematicsError::InvalidLength => {
                write!(f, "muscle length is not a finite positive number")
            }
            KinematicsError::NoConvergence => write!(f, "forward kinematics did not converge"),
            KinematicsError::Unreachable { residual } => write!(
                f,
                "no pose has these lengths: the closest misses them by {:.3} mm",
                residual * 1e3
            ),
        }
    }
}

impl core::error::Error for KinematicsError {}

impl CarrGeometry {
    /// Inverse kinematics: the four muscle lengths (m) at footplate angles `θ_x, θ_y,
    /// θ_z` (rad).
    pub fn lengths_xyz(&self, tx: f64, ty: f64, tz: f64) -> [f64; MUSCLES] {
        let r = rot_z(tz) * rot_y(ty) * rot_x(tx);
        core::array::from_fn(|i| (self.ufp[i] - (self.o_m + r * self.mp[i])).norm())
    }

    /// Inverse kinematics with `θ_z = 0`, as in every experiment of paper B.
    pub fn lengths(&self, theta: &Vector2<f64>) -> [f64; MUSCLES] {
        self.lengths_xyz(theta[0], theta[1], 0.0)
    }

    /// `∂L_i/∂(θ_x, θ_y)` at `θ_z = 0`, m/rad (4×2).
    pub fn length_jacobian(&self, theta: &Vector2<f64>) -> SMatrix<f64, MUSCLES, 2> {
        let (rx, ry) = (rot_x(theta[0]), rot_y(theta[1]));
        let r = ry * rx;
        let (dx, dy) = (ry * drot_x(theta[0]), drot_y(theta[1]) * rx);
        let mut j = SMatrix::<f64, MUSCLES, 2>::zeros();
        for i in 0..MUSCLES {
            let d = self.ufp[i] - (self.o_m + r * self.mp[i]);
            let l = d.norm();
            j[(i, 0)] = -d.dot(&(dx * self.mp[i])) / l;
            j[(i, 1)] = -d.dot(&(dy * self.mp[i])) / l;
        }
        j
    }

    /// Forward kinematics: the angles `(θ_x, θ_y)` (with `θ_z = 0`) whose four lengths
    /// best match `lengths` in least squares, by Gauss–Newton from level. Converges to
    /// 1e-12 rad in a few iterations for poses within ±0.5 rad.
    pub fn angles(&self, lengths: &[f64; MUSCLES]) -> Result<Vector2<f64>, KinematicsError> {
        if lengths.iter().any(|l| !l.is_finite() || *l <= 0.0) {
            return Err(KinematicsError::InvalidLength);
        }
        let mut theta = Vector2::zeros();
        for _ in 0..50 {
            let l = self.lengths(&theta);
            let r = SVector::<f64, MUSCLES>::from_fn(|i, _| l[i] - lengths[i]);
            let j = self.length_jacobian(&theta);
            let jtj: Matrix2<f64> = j.transpose() * j;
            let step =
                jtj.try_inverse().ok_or(KinematicsError::NoConvergence)? * (j.transpose() * r);
            theta -= step;
            if !theta.iter().all(|t| t.is_finite()) {
                return Err(KinematicsError::NoConvergence);
            }
            if step.norm() < 1e-14 {
                break;
            }
        }
        let residual = self
            .lengths(&theta)
            .iter()
            .zip(lengths)
            .map(|(a, b)| libm::fabs(a - b))
            .fold(0.0, f64::max);
        if residual <= REACH_TOLERANCE {
            Ok(theta)
        } else {
            Err(KinematicsError::Unreachable { residual })
        }
    }
}

/// Linear map between muscle lengths and paper B's scaled lengths in `[0, 10]`
/// (10 at `l_min`, the most contracted; see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LengthScale {
    /// Length that scales to 10, m.
    pub l_min: f64,
    /// Length that scales to 0, m.
    pub l_max: f64,
}

impl Default for LengthScale {
    /// Neutral length (558.15 mm) ± 50 mm (assumed; see the module docs).
    fn default() -> Self {
        let l0 = CarrGeometry::default().lengths(&Vector2::zeros())[0];
        LengthScale {
            l_min: l0 - 0.05,
            l_max: l0 + 0.05,
        }
    }
}

impl LengthScale {
    /// Scaled value of a length in m.
    pub fn scale(&self, length: f64) -> f64 {
        10.0 * (self.l_max - length) / (self.l_max - self.l_min)
    }

    /// Length in m of a scaled value.
    pub fn unscale(&self, scaled: f64) -> f64 {
        self.l_max - scaled * (self.l_max - self.l_min) / 10.0
    }
}

/// Parameters of the CARR truth plant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CarrParams {
    /// Attachment geometry (Table 1).
    pub geometry: CarrGeometry,
    /// Muscle force model (published DMSP-20-400N fit).
    pub muscle: DmspMuscle,
    /// Length of the whole muscle assembly at zero contraction, m. Assumed: the
    /// muscles sit at 10 % contraction at the neutral pose (558.15 mm), a typical
    /// pre-tension that keeps them taut over the ±0.3 rad range.
    pub slack_length: f64,
    /// Regulator output at 10 V, Pa (FESTO VPPM 0–6 bar).
    pub p_max: f64,
    /// Regulator command range, V.
    pub v_max: f64,
    /// First-order lag of regulator plus muscle volume, s. Assumed 0.1 s: VPPM
    /// regulators answer in tens of ms; filling a 20 mm muscle slows that.
    pub regulator_tau: f64,
    /// Footplate inertia about O_m for θ_x and θ_y, kg·m². Assumed: 2 kg plate of
    /// 0.30 × 0.20 m hanging 0.12 m below O_m, `m h² + m (a² + b²)/12` ≈ 0.045.
    pub inertia: Vector2<f64>,
    /// Footplate mass, kg (assumed 2 kg, aluminium plate with foot straps).
    pub mass: f64,
    /// Depth of the footplate's centre of mass below O_m, m (assumed h = 0.12 m,
    /// the moving attachment points' depth).
    pub com_depth: f64,
    /// Linkage stiffness, N·m/rad: the restoring stiffness of the linkage, its bushings
    /// and the muscles' sleeves about the neutral pose. Calibrated (assumed value, fitted
    /// to paper B): 250 N·m/rad makes paper B's identification pipeline (its excitation,
    /// its swarm) find a single-model static gain `P₃/P₁` of 0.86 scaled units per volt,
    /// Table 2's being 0.81 (+6 %); with 5 N·m/rad it found 2.35 and the muscles swept
    /// most of their range. Table 2's natural frequency (0.74 rad/s) is not reached by any
    /// value: the 0.05 Hz excitation fixes the gain and the phase at one frequency, and
    /// the fit's `P₁` runs to its search bound on this plant.
    pub linkage_stiffness: f64,
    /// Viscous damping (linkage and muscle sleeves), N·m·s/rad (assumed 1.0).
    pub damping: f64,
    /// Coulomb friction torque, N·m (assumed 0.3).
    pub friction: f64,
    /// Velocity scale of the smoothed friction `τ_c tanh(ω/ω_s)`, rad/s (assumed 0.01;
    /// smooth so RK4 stays accurate).
    pub friction_velocity: f64,
    /// Gravity, m/s².
    pub gravity: f64,
}

impl Default for CarrParams {
    fn default() -> Self {
        let geometry = CarrGeometry::default();
        let muscle = DmspMuscle::default();
        let l0 = geometry.lengths(&Vector2::zeros())[0];
        let (m, h, a, b) = (2.0, 0.12, 0.30, 0.20);
        let j = m * h * h + m * (a * a + b * b) / 12.0;
        CarrParams {
            geometry,
            muscle,
            slack_length: l0 + 0.10 * muscle.nominal_length,
            p_max: 6.0 * PA_PER_BAR,
            v_max: 10.0,
            regulator_tau: 0.1,
            inertia: Vector2::new(j, j),
            mass: m,
            com_depth: h,
            linkage_stiffness: 250.0,
            damping: 1.0,
            friction: 0.3,
            friction_velocity: 0.01,
            gravity: STANDARD_GRAVITY,
        }
    }
}

/// The CARR truth plant (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Carr {
    /// Its parameters.
    pub params: CarrParams,
}

impl Carr {
    /// Contraction (fraction) of each muscle at angles `theta`.
    pub fn contractions(&self, theta: &Vector2<f64>) -> [f64; MUSCLES] {
        let p = &self.params;
        let l = p.geometry.lengths(theta);
        core::array::from_fn(|i| (p.slack_length - l[i]) / p.muscle.nominal_length)
    }

    /// Muscle forces (N) at angles `theta` and pressures `pressures` (Pa).
    pub fn forces(&self, theta: &Vector2<f64>, pressures: &[f64; MUSCLES]) -> [f64; MUSCLES] {
        let k = self.contractions(theta);
        core::array::from_fn(|i| self.params.muscle.force(pressures[i], k[i]))
    }

    /// Pressure (Pa) the regulator settles at for a command of `volts`.
    pub fn regulator_pressure(&self, volts: f64) -> f64 {
        let p = &self.params;
        let v = if volts.is_nan() {
            0.0
        } else {
            volts.clamp(0.0, p.v_max)
        };
        p.p_max * v / p.v_max
    }

    /// The steady state reached with commands `volts`: pressures settle at the
    /// regulator outputs and the angles where the torques balance (Newton's method on
    /// the torque balance from level). `None` if that does not converge.
    pub fn equilibrium(&self, volts: &[f64; MUSCLES]) -> Option<SVector<f64, 8>> {
        let pressures: [f64; MUSCLES] = core::array::from_fn(|i| self.regulator_pressure(volts[i]));
        let mut x = SVector::<f64, 8>::zeros();
        for i in 0..MUSCLES {
            x[4 + i] = pressures[i];
        }
        let u = SVector::from(*volts);
        let accel = |x: &SVector<f64, 8>| {
            let d = self.derivative(0.0, x, &u);
            Vector2::new(d[2], d[3])
        };
        for _ in 0..100 {
            let f = accel(&x);
            if f.norm() < 1e-10 {
                return Some(x);
            }
            let mut jac = Matrix2::zeros();
            for k in 0..2 {
                let (mut xp, mut xm) = (x, x);
                xp[k] += 1e-7;
                xm[k] -= 1e-7;
                jac.set_column(k, &((accel(&xp) - accel(&xm)) / 2e-7));
            }
            let step = jac.try_inverse()? * f;
            x[0] -= step[0];
            x[1] -= step[1];
        }
        None
    }
}

impl Plant<8, MUSCLES> for Carr {
    fn derivative(
        &self,
        _t: f64,
        x: &SVector<f64, 8>,
        u: &SVector<f64, MUSCLES>,
    ) -> SVector<f64, 8> {
        let p = &self.params;
        let theta = Vector2::new(x[0], x[1]);
        let omega = Vector2::new(x[2], x[3]);
        let pressures = [x[4], x[5], x[6], x[7]];
        let f = SVector::<f64, MUSCLES>::from(self.forces(&theta, &pressures));
        let jac = p.geometry.length_jacobian(&theta);
        let (sx, cx) = libm::sincos(theta[0]);
        let (sy, cy) = libm::sincos(theta[1]);
        let gravity = Vector2::new(sx * cy, cx * sy) * (-p.mass * p.gravity * p.com_depth);
        let friction = omega.map(|w| p.friction * libm::tanh(w / p.friction_velocity));
        let torque =
            -(jac.transpose() * f) - theta * p.linkage_stiffness - omega * p.damping - friction
                + gravity;
        let mut dx = SVector::<f64, 8>::zeros();
        dx[0] = omega[0];
        dx[1] = omega[1];
        dx[2] = torque[0] / p.inertia[0];
        dx[3] = torque[1] / p.inertia[1];
        for i in 0..MUSCLES {
            dx[4 + i] = (self.regulator_pressure(u[i]) - pressures[i]) / p.regulator_tau;
        }
        dx
    }

    fn saturate(&self, u: &SVector<f64, MUSCLES>) -> SVector<f64, MUSCLES> {
        u.map(|v| {
            if v.is_nan() {
                0.0
            } else {
                v.clamp(0.0, self.params.v_max)
            }
        })
    }
}

impl Measured<8, 2> for Carr {
    fn measure(&self, x: &SVector<f64, 8>) -> SVector<f64, 2> {
        Vector2::new(x[0], x[1])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simulate_hold;

    #[test]
    fn reference_check_values() {
        let g = CarrGeometry::default();
        for l in g.lengths(&Vector2::zeros()) {
            assert!((l * 1000.0 - 558.15).abs() < 0.005, "{l}");
        }
        let l = g.lengths(&Vector2::new(0.2, 0.0));
        let expected = [541.58, 541.58, 571.36, 571.36];
        for i in 0..4 {
            assert!(
                (l[i] * 1000.0 - expected[i]).abs() < 0.005,
                "L{} = {}",
                i + 1,
                l[i] * 1000.0
            );
        }
        // θ_y drives left vs right: PAMs 1, 4 (x > 0) against 2, 3.
        let l = g.lengths(&Vector2::new(0.0, 0.2));
        assert!(
            (l[0] - l[3]).abs() < 1e-12
                && (l[1] - l[2]).abs() < 1e-12
                && (l[0] - l[1]).abs() > 0.01
        );
    }

    #[test]
    fn forward_inverts_inverse_on_a_grid() {
        let g = CarrGeometry::default();
        let n = 13;
        let mut worst: f64 = 0.0;
        for i in 0..n {
            for j in 0..n {
                let t = Vector2::new(
                    -0.3 + 0.6 * i as f64 / (n - 1) as f64,
                    -0.3 + 0.6 * j as f64 / (n - 1) as f64,
                );
                let back = g.angles(&g.lengths(&t)).unwrap();
                worst = worst.max((back - t).abs().max());
            }
        }
        assert!(worst < 1e-9, "worst round-trip error {worst} rad");
    }

    #[test]
    fn forward_kinematics_rejects_bad_lengths() {
        let g = CarrGeometry::default();
        assert_eq!(
            g.angles(&[0.5, f64::NAN, 0.5, 0.5]),
            Err(KinematicsError::InvalidLength)
        );
        assert_eq!(
            g.angles(&[0.5, -1.0, 0.5, 0.5]),
            Err(KinematicsError::InvalidLength)
        );
        // Lengths no pose has: four equal 10 m lengths (level's are 0.558 m) and an
        // alternating pattern; the error gives the mismatch of the closest pose.
        for lengths in [[10.0; 4], [0.1, 1.0, 0.1, 1.0]] {
            match g.angles(&lengths) {
                Err(KinematicsError::Unreachable { residual }) => {
                    assert!(residual > 0.1, "{lengths:?}: {residual}")
                }
                other => panic!("{lengths:?}: {other:?}"),
            }
        }
        // Lengths of a real pose, rounded to 0.01 mm as paper B prints them, are reached.
        let l = g
            .lengths(&Vector2::new(0.2, 0.0))
            .map(|v| (v * 1e5).round() / 1e5);
        assert!((g.angles(&l).unwrap()[0] - 0.2).abs() < 1e-3);
    }

    #[test]
    fn length_jacobian_matches_finite_differences() {
        let g = CarrGeometry::default();
        let t = Vector2::new(0.17, -0.23);
        let j = g.length_jacobian(&t);
        for k in 0..2 {
            let mut e = Vector2::zeros();
            e[k] = 1e-6;
            let (lp, lm) = (g.lengths(&(t + e)), g.lengths(&(t - e)));
            for i in 0..4 {
                assert!(((lp[i] - lm[i]) / 2e-6 - j[(i, k)]).abs() < 1e-8);
            }
        }
    }

    #[test]
    fn scaling_round_trips_and_spans_zero_to_ten() {
        let s = LengthScale::default();
        assert!((s.scale(s.l_min) - 10.0).abs() < 1e-12 && s.scale(s.l_max).abs() < 1e-12);
        assert!((s.scale(0.55815) - 5.0).abs() < 1e-3);
        for &v in &[0.0, 2.5, 7.3, 10.0] {
            assert!((s.scale(s.unscale(v)) - v).abs() < 1e-12);
        }
    }

    #[test]
    fn upper_pressure_tilts_the_plate_the_way_the_upper_lengths_shorten() {
        let carr = Carr::default();
        let x = carr.equilibrium(&[6.0, 6.0, 4.0, 4.0]).unwrap();
        assert!(x[0].abs() > 0.01, "θx = {}", x[0]);
        assert!(x[1].abs() < 1e-9);
        let l = carr.params.geometry.lengths(&Vector2::new(x[0], x[1]));
        assert!(
            l[0] < l[3],
            "the pressurised upper muscles should be the shorter ones"
        );
        // Symmetric commands hold the plate level.
        let level = carr.equilibrium(&[5.0; 4]).unwrap();
        assert!(level[0].abs() < 1e-9 && level[1].abs() < 1e-9);
    }

    #[test]
    fn simulation_settles_at_the_equilibrium() {
        let carr = Carr::default();
        let v = [6.5, 3.5, 4.0, 6.0];
        let eq = carr.equilibrium(&v).unwrap();
        let mut x = SVector::<f64, 8>::zeros();
        for i in 0..4 {
            x[4 + i] = carr.regulator_pressure(5.0);
        }
        let x = simulate_hold(&carr, 0.0, &x, &SVector::from(v), 5.0, 5000);
        assert!(
            (x - eq).fixed_rows::<2>(0).abs().max() < 2e-4,
            "{:?} vs {:?}",
            x.fixed_rows::<2>(0),
            eq.fixed_rows::<2>(0)
        );
    }
}
