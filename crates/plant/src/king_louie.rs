//! King Louie: paper A's 4-DoF inflatable arm.
//!
//! A serial chain of four revolute joints ([`crate::rigid_body`]), each driven by an
//! antagonistic pair of chambers ([`crate::joint`]), with a point payload at the end
//! effector that can be attached and removed during a run.
//!
//! State (paper A Eq 2, in blocks) `x = [q̇₁…q̇₄, q₁…q₄, p⁺₁…p⁺₄, p⁻₁…p⁻₄]`, input
//! (Eq 3) `u = [p⁺_des,1…4, p⁻_des,1…4]` in Pa gauge, measurement `y = [q, p⁺, p⁻]`.
//!
//! ```text
//! M(q) q̈ + (C(q, q̇) + K_d) q̇ + K_p q + g(q) = K_γ⁺ p⁺ − K_γ⁻ p⁻ + τ_stop     (Eq 1, 4)
//! ṗ± = −α± p± + β± clip(p±_des)                                               (Eq 4, 5)
//! ```
//!
//! `g(q) = ∂V/∂q` holds the arm against gravity, so the paper's gravity term in
//! `ẋ = A(x) x + B u + M⁻¹G` (Eq 1) is `M⁻¹G = −M⁻¹ g(q)` in the q̈ rows.
//!
//! ## Geometry (assumed: link data are not public)
//! Joint 1 turns about the vertical; joints 2–4 turn about parallel horizontal axes,
//! so gravity loads the three controlled joints. At `q = 0` the arm points straight
//! out horizontally (the pose of largest gravity load); positive `q₂…q₄` lift it.
//!
//! | link | mass kg | length m | shape (inertia) | source |
//! |---|---|---|---|---|
//! | 1 shoulder | 0.30 | 0.10 (vertical) | cylinder r = 0.06 | assumed |
//! | 2 upper arm | 0.90 | 0.30 | cylinder r = 0.06 | assumed |
//! | 3 forearm | 0.70 | 0.25 | cylinder r = 0.05 | assumed |
//! | 4 wrist + gripper | 0.40 | 0.15 | cylinder r = 0.04 | assumed |
//!
//! Total 2.3 kg and a 0.70 m reach from the shoulder, matching the paper's "each arm
//! weighs about five pounds" and REFERENCE.md's plausible reach of 0.6–0.8 m. Joint
//! stiffness, damping, torque constants and pressure loops are the public values
//! (REFERENCE.md); chamber range 0–20 psig (paper); joint range ±120° (public).

use crate::dynamics::{Measured, Plant};
use crate::joint::{AntagonisticJoint, ChamberGains};
use crate::linearize::ContinuousAffine;
use crate::rigid_body::{axis_angle, christoffel, JointFrame, LinkInertia, SerialChain};
use crate::units::{deg_to_rad, STANDARD_GRAVITY};
use crate::urdf::{write_urdf, LinkVisual};
use crate::yaw_planar::YawPlanarChain;
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// Number of joints.
pub const JOINTS: usize = 4;
/// Number of states, `4 · JOINTS`.
pub const STATES: usize = 16;
/// Number of inputs, `2 · JOINTS`.
pub const INPUTS: usize = 8;

/// King Louie's parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KingLouieParams {
    /// The rigid arm without payload.
    pub chain: SerialChain<JOINTS>,
    /// The four joints' chambers, stiffness and damping.
    pub joints: [AntagonisticJoint; JOINTS],
    /// Where a payload sits, in link 4's frame (the gripper at the link's end), m.
    pub end_effector: Vector3<f64>,
    /// Joint ranges ±limit, rad (public: 120°).
    pub limit: f64,
    /// End-stop stiffness beyond the range, N·m/rad (assumed).
    pub stop_stiffness: f64,
    /// End-stop damping beyond the range, N·m·s/rad (assumed).
    pub stop_damping: f64,
}

/// Link lengths of links 2–4 (upper arm, forearm, wrist), m (assumed, see module docs).
pub const LINK_LENGTHS: [f64; 3] = [0.30, 0.25, 0.15];

impl Default for KingLouieParams {
    fn default() -> Self {
        let [l2, l3, l4] = LINK_LENGTHS;
        let z = Vector3::z();
        let shoulder = JointFrame {
            origin: Vector3::zeros(),
            rotation: Matrix3::identity(),
            axis: z,
        };
        // Joint 2's axis is horizontal: rotate the frame +90° about x (URDF rpy π/2 0 0).
        let pitch = JointFrame {
            origin: Vector3::new(0.0, 0.0, 0.10),
            rotation: axis_angle(&Vector3::x(), core::f64::consts::FRAC_PI_2),
            axis: z,
        };
        let along = |l: f64| JointFrame {
            origin: Vector3::new(l, 0.0, 0.0),
            rotation: Matrix3::identity(),
            axis: z,
        };
        // Link 1 is a vertical cylinder; its axial inertia is about z.
        let (m1, r1, h1) = (0.30, 0.06, 0.10);
        let link1 = LinkInertia {
            mass: m1,
            com: Vector3::new(0.0, 0.0, h1 / 2.0),
            inertia: Matrix3::from_diagonal(&Vector3::new(
                m1 * (3.0 * r1 * r1 + h1 * h1) / 12.0,
                m1 * (3.0 * r1 * r1 + h1 * h1) / 12.0,
                0.5 * m1 * r1 * r1,
            )),
        };
        let cyl = |m: f64, r: f64, l: f64| {
            LinkInertia::cylinder_x(m, r, l, Vector3::new(l / 2.0, 0.0, 0.0))
        };
        KingLouieParams {
            chain: SerialChain {
                joints: [shoulder, pitch, along(l2), along(l3)],
                links: [
                    link1,
                    cyl(0.90, 0.06, l2),
                    cyl(0.70, 0.05, l3),
                    cyl(0.40, 0.04, l4),
                ],
                gravity: Vector3::new(0.0, 0.0, -STANDARD_GRAVITY),
            },
            joints: [
                AntagonisticJoint::king_louie(0),
                AntagonisticJoint::king_louie(1),
                AntagonisticJoint::king_louie(2),
                AntagonisticJoint::king_louie(3),
            ],
            end_effector: Vector3::new(l4, 0.0, 0.0),
            limit: deg_to_rad(120.0),
            stop_stiffness: 200.0,
            stop_damping: 5.0,
        }
    }
}

/// The King Louie arm plant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KingLouie {
    params: KingLouieParams,
    payload: f64,
    /// `params.chain` with the payload merged into link 4.
    loaded: SerialChain<JOINTS>,
    /// `loaded` in closed form, when it has the shape (the default arm's does): the
    /// truth's forward dynamics and the arm terms then take about a tenth of the
    /// general algorithms' floating-point operations.
    closed_form: Option<YawPlanarChain<JOINTS>>,
    /// Each joint's chamber torque constants in N·m/Pa: `params`' per-psi values
    /// converted once, where the derivative would divide by the psi eight times.
    gains: [ChamberGains; JOINTS],
}

impl Default for KingLouie {
    fn default() -> Self {
        KingLouie::new(KingLouieParams::default())
    }
}

/// How Coupling-Torque MPC (paper A Eq 6) splits the arm into per-joint models over
/// each joint's own states `[q̇_i, q_i, p⁺_i, p⁻_i]`; see [`KingLouie::coupling_form`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum CouplingSplit {
    /// Eq 6 read on Eq 4's `A(x)`: joint `i`'s own blocks (rows of `M⁻¹`), every other
    /// joint's states times `A_ij` held in `d_i`. Exact at `x`, but it holds terms of
    /// `M⁻¹`'s large off-diagonals times newton-metres, which cancel only when the
    /// model's gravity is right.
    Blocks,
    /// The split at the torque level, as the name "Coupling-Torque" describes:
    /// `M_ii q̈_i + (C_ii + K_d) q̇_i + K_p q_i = K_γ⁺ p⁺_i − K_γ⁻ p⁻_i − τ_c,i` with
    /// `τ_c,i = g_i + Σ_{j≠i} (M_ij q̈_j + C_ij q̇_j)` held, `q̈_j` from the model at `x`.
    /// Exact at `x`.
    Torque,
    /// The torque-level split with the other joints' accelerations taken as zero:
    /// `τ_c,i = g_i + Σ_{j≠i} C_ij q̇_j`. Not exact at `x` (q̈_i becomes
    /// `(M q̈)_i / M_ii`), but a payload the model lacks enters only as the gravity torque
    /// it is; the most robust of the three in closed loop with an unknown payload.
    #[default]
    QuasiStatic,
    /// [`CouplingSplit::QuasiStatic`] with the joint's own gravity linearised in its
    /// own angle: `g_i(q) ≈ g_i(q₀) + ∂g_i/∂q_i (q_i − q_i,₀)`, the slope joining the
    /// stiffness (`K_p + ∂g_i/∂q_i`). Equal to `QuasiStatic` at `x`; over a horizon in
    /// which the joint swings tens of degrees it predicts the gravity torque the swing
    /// brings, where a held `g_i` does not (a payload's gravity is that torque).
    Linearised,
}

/// The arm's rigid-body terms at one state (see [`KingLouie::terms`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmTerms {
    /// Mass matrix `M(q)`.
    pub m: SMatrix<f64, JOINTS, JOINTS>,
    /// `M(q)⁻¹` (the identity if `M` is not positive definite, which a physical chain
    /// never is).
    pub minv: SMatrix<f64, JOINTS, JOINTS>,
    /// Coriolis matrix `C(q, q̇)` from Christoffel symbols.
    pub c: SMatrix<f64, JOINTS, JOINTS>,
    /// Gravity torque `g(q)`.
    pub g: SVector<f64, JOINTS>,
}

/// Splits a state into `(q̇, q, p⁺, p⁻)`.
pub fn split_state(x: &SVector<f64, STATES>) -> [SVector<f64, JOINTS>; 4] {
    let block = |k: usize| SVector::<f64, JOINTS>::from_fn(|i, _| x[k * JOINTS + i]);
    [block(0), block(1), block(2), block(3)]
}

impl KingLouie {
    /// An arm with no payload.
    pub fn new(params: KingLouieParams) -> Self {
        KingLouie {
            params,
            payload: 0.0,
            loaded: params.chain,
            closed_form: YawPlanarChain::from_chain(&params.chain),
            gains: core::array::from_fn(|i| params.joints[i].chamber_gains()),
        }
    }

    /// The parameters.
    pub fn params(&self) -> &KingLouieParams {
        &self.params
    }

    /// The payload now in the gripper, kg.
    pub fn payload(&self) -> f64 {
        self.payload
    }

    /// Attaches a point payload of `mass` kg at the end effector (0 removes it).
    /// Negative or non-finite masses are treated as 0.
    pub fn set_payload(&mut self, mass: f64) {
        let mass = if mass.is_finite() && mass > 0.0 {
            mass
        } else {
            0.0
        };
        self.payload = mass;
        self.loaded = self.params.chain;
        self.loaded.links[JOINTS - 1] =
            self.params.chain.links[JOINTS - 1].with_point_mass(mass, &self.params.end_effector);
        self.closed_form = YawPlanarChain::from_chain(&self.loaded);
    }

    /// The rigid chain including the payload.
    pub fn chain(&self) -> &SerialChain<JOINTS> {
        &self.loaded
    }

    /// End-effector position in the base frame, m.
    pub fn end_effector_position(&self, q: &SVector<f64, JOINTS>) -> Vector3<f64> {
        self.loaded
            .point_position(q, JOINTS - 1, &self.params.end_effector)
    }

    fn stop_torques(
        &self,
        q: &SVector<f64, JOINTS>,
        qd: &SVector<f64, JOINTS>,
    ) -> SVector<f64, JOINTS> {
        let p = &self.params;
        SVector::from_fn(|i, _| {
            let over = if q[i] > p.limit {
                q[i] - p.limit
            } else if q[i] < -p.limit {
                q[i] + p.limit
            } else {
                return 0.0;
            };
            -p.stop_stiffness * over - p.stop_damping * qd[i]
        })
    }

    /// Joint torques from the chambers, stiffness, damping and end stops.
    fn actuation(&self, x: &SVector<f64, STATES>) -> SVector<f64, JOINTS> {
        let [qd, q, pp, pm] = split_state(x);
        let stops = self.stop_torques(&q, &qd);
        SVector::from_fn(|i, _| {
            self.gains[i].torque(pp[i], pm[i])
                + self.params.joints[i].passive_torque(q[i], qd[i])
                + stops[i]
        })
    }

    /// Paper A's Eq 1 form at state `x`: `ẋ = A(x) x + B u + d` with A's block rows
    /// `[−M⁻¹(C + K_d), −M⁻¹K_p, M⁻¹K_γ⁺, −M⁻¹K_γ⁻]`, `[I 0 0 0]`, `[0 0 K_α⁺ 0]`,
    /// `[0 0 0 K_α⁻]` (Eq 4), B of Eq 5, and `d = [−M⁻¹ g(q); 0; 0; 0]` (the paper's
    /// `M⁻¹G`). `C` is the Christoffel-symbol matrix, so `A(x) x + B u + d` equals the
    /// truth model's derivative inside the joint range and the pressure limits.
    pub fn paper_form(&self, x: &SVector<f64, STATES>) -> ContinuousAffine<STATES, INPUTS> {
        self.coupling_form(x, CouplingSplit::Blocks)
    }

    /// The affine model at `x` written for the per-joint split `split` of
    /// Coupling-Torque MPC (paper A Eq 6): [`CouplingSplit::Blocks`] is
    /// [`Self::paper_form`]; the torque-level splits keep in joint `i`'s q̈ row only its
    /// own `[−(C_ii + K_d), −K_p, K_γ⁺, −K_γ⁻] / M_ii` and put the coupling torque
    /// `τ_c,i` into the drift, `d_i = −τ_c,i / M_ii`, so that each joint's own 4×4 block
    /// and `d_i` are the per-joint model. `M`, `C` and `g` are computed once.
    pub fn coupling_form(
        &self,
        x: &SVector<f64, STATES>,
        split: CouplingSplit,
    ) -> ContinuousAffine<STATES, INPUTS> {
        self.coupling_form_with(&self.terms(x), x, split)
    }

    /// The rigid-body terms `M`, `M⁻¹`, `C` and `g` at `x`: one evaluation that every
    /// block of a control tick shares (the coupling split, the MRAC regressor's paper
    /// form, Eq 12's inertia). In closed form ([`YawPlanarChain`]) when the arm has
    /// the shape, as the default arm does; by the general algorithms otherwise.
    pub fn terms(&self, x: &SVector<f64, STATES>) -> ArmTerms {
        let [qd, q, _, _] = split_state(x);
        let c = match &self.closed_form {
            Some(arm) => christoffel(&arm.mass_matrix_partials(&q), &qd),
            None => self.loaded.coriolis_matrix(&q, &qd),
        };
        ArmTerms {
            c,
            ..self.static_terms(x)
        }
    }

    /// [`Self::terms`] without the Coriolis matrix (`c` is zero): what needs only the
    /// configuration (mass matrix and gravity) at a third of the cost.
    pub fn static_terms(&self, x: &SVector<f64, STATES>) -> ArmTerms {
        let [_, q, _, _] = split_state(x);
        let chain = &self.loaded;
        // The closed form's bias at rest is g.
        let (m, g) = match &self.closed_form {
            Some(arm) => arm.terms(&q, &SVector::zeros()),
            None => (chain.mass_matrix(&q), chain.gravity(&q)),
        };
        let minv = m
            .cholesky()
            .map(|c| c.inverse())
            .unwrap_or_else(SMatrix::identity);
        ArmTerms {
            m,
            minv,
            c: SMatrix::zeros(),
            g,
        }
    }

    /// [`Self::coupling_form`] from terms already evaluated at `x` by [`Self::terms`].
    pub fn coupling_form_with(
        &self,
        terms: &ArmTerms,
        x: &SVector<f64, STATES>,
        split: CouplingSplit,
    ) -> ContinuousAffine<STATES, INPUTS> {
        let [qd, _, _, _] = split_state(x);
        let ArmTerms { m, minv, c, g } = *terms;
        let n = JOINTS;
        let diag = |f: &dyn Fn(&AntagonisticJoint) -> f64| {
            SMatrix::<f64, JOINTS, JOINTS>::from_fn(|i, k| {
                if i == k {
                    f(&self.params.joints[i])
                } else {
                    0.0
                }
            })
        };
        // The q̈ rows of Eq 4: `Blocks` keeps them and `Torque` reads them (for the
        // coupling M_ij q̈_j); every other split overwrites them unread.
        let full_rows = matches!(split, CouplingSplit::Blocks | CouplingSplit::Torque);
        let mut a = SMatrix::<f64, STATES, STATES>::zeros();
        if full_rows {
            let kd = diag(&|j| j.damping);
            let kp = diag(&|j| j.stiffness);
            let gp = diag(&|j| j.gamma_plus());
            let gm = diag(&|j| j.gamma_minus());
            a.fixed_view_mut::<JOINTS, JOINTS>(0, 0)
                .copy_from(&(-minv * (c + kd)));
            a.fixed_view_mut::<JOINTS, JOINTS>(0, n)
                .copy_from(&(-minv * kp));
            a.fixed_view_mut::<JOINTS, JOINTS>(0, 2 * n)
                .copy_from(&(minv * gp));
            a.fixed_view_mut::<JOINTS, JOINTS>(0, 3 * n)
                .copy_from(&(-minv * gm));
        }
        let mut b = SMatrix::<f64, STATES, INPUTS>::zeros();
        for i in 0..n {
            let j = &self.params.joints[i];
            a[(n + i, i)] = 1.0;
            a[(2 * n + i, 2 * n + i)] = -j.alpha_plus;
            a[(3 * n + i, 3 * n + i)] = -j.alpha_minus;
            b[(2 * n + i, i)] = j.beta_plus;
            b[(3 * n + i, n + i)] = j.beta_minus;
        }
        let mut d = SVector::<f64, STATES>::zeros();
        if full_rows {
            d.fixed_rows_mut::<JOINTS>(0).copy_from(&(-minv * g));
        }
        let mut form = ContinuousAffine { a, b, d };
        if split == CouplingSplit::Blocks {
            return form;
        }
        // q̈ of the full model at x, for the inertial coupling M_ij q̈_j (the input's
        // effect enters through the pressures, which are states).
        let qdd = if split == CouplingSplit::Torque {
            (form.a * x + form.d).fixed_rows::<JOINTS>(0).into_owned()
        } else {
            SVector::<f64, JOINTS>::zeros()
        };
        let slope = if split == CouplingSplit::Linearised {
            self.gravity_slopes(x)
        } else {
            SVector::<f64, JOINTS>::zeros()
        };
        let q = x.fixed_rows::<JOINTS>(n).into_owned();
        for i in 0..n {
            let j = &self.params.joints[i];
            let mii = m[(i, i)];
            for col in 0..STATES {
                form.a[(i, col)] = 0.0;
            }
            form.a[(i, i)] = -(c[(i, i)] + j.damping) / mii;
            form.a[(i, n + i)] = -(j.stiffness + slope[i]) / mii;
            form.a[(i, 2 * n + i)] = j.gamma_plus() / mii;
            form.a[(i, 3 * n + i)] = -j.gamma_minus() / mii;
            let mut tau_c = g[i] - slope[i] * q[i];
            for k in (0..n).filter(|&k| k != i) {
                tau_c += c[(i, k)] * qd[k];
                if split == CouplingSplit::Torque {
                    tau_c += m[(i, k)] * qdd[k];
                }
            }
            form.d[i] = -tau_c / mii;
        }
        form
    }
}

impl KingLouie {
    /// `∂g_i/∂q_i` of the model's gravity torque at `x`'s angles, N·m/rad, exactly
    /// ([`SerialChain::gravity_slopes`]).
    pub fn gravity_slopes(&self, x: &SVector<f64, STATES>) -> SVector<f64, JOINTS> {
        self.loaded
            .gravity_slopes(&x.fixed_rows::<JOINTS>(JOINTS).into_owned())
    }

    /// Writes the arm (with the current payload merged into link 4) as URDF text.
    pub fn write_urdf<W: core::fmt::Write>(&self, out: &mut W) -> core::fmt::Result {
        let [l2, l3, l4] = LINK_LENGTHS;
        let visual = |length: f64, radius: f64, along_z: bool| LinkVisual {
            length,
            radius,
            along_z,
        };
        let visuals = [
            visual(0.10, 0.06, true),
            visual(l2, 0.06, false),
            visual(l3, 0.05, false),
            visual(l4, 0.04, false),
        ];
        // Effort: the + chamber's torque at full pressure.
        let effort = self.params.joints[0].chamber_torque(self.params.joints[0].p_max, 0.0);
        let ee = self.params.end_effector;
        write_urdf(
            out,
            "king_louie",
            &self.loaded,
            &visuals,
            self.params.limit,
            effort,
            Some([ee.x, ee.y, ee.z]),
        )
    }
}

impl Plant<STATES, INPUTS> for KingLouie {
    fn derivative(
        &self,
        _t: f64,
        x: &SVector<f64, STATES>,
        u: &SVector<f64, INPUTS>,
    ) -> SVector<f64, STATES> {
        let [qd, q, pp, pm] = split_state(x);
        let tau = self.actuation(x);
        let qdd = match &self.closed_form {
            Some(arm) => arm.forward_dynamics(&q, &qd, &tau),
            None => self.loaded.forward_dynamics(&q, &qd, &tau),
        }
        .unwrap_or_else(SVector::zeros);
        let mut dx = SVector::<f64, STATES>::zeros();
        for i in 0..JOINTS {
            let (dpp, dpm) =
                self.params.joints[i].pressure_rates((pp[i], pm[i]), (u[i], u[JOINTS + i]));
            dx[i] = qdd[i];
            dx[JOINTS + i] = qd[i];
            dx[2 * JOINTS + i] = dpp;
            dx[3 * JOINTS + i] = dpm;
        }
        dx
    }

    fn saturate(&self, u: &SVector<f64, INPUTS>) -> SVector<f64, INPUTS> {
        SVector::from_fn(|k, _| self.params.joints[k % JOINTS].clip_pressure(u[k]))
    }
}

/// King Louie's sensors: joint angles (from the motion trackers) and the eight
/// chamber pressure sensors (paper A, Section II), `y = [q₁…₄, p⁺₁…₄, p⁻₁…₄]`.
impl Measured<STATES, 12> for KingLouie {
    fn measure(&self, x: &SVector<f64, STATES>) -> SVector<f64, 12> {
        SVector::from_fn(|k, _| x[JOINTS + k])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::noise::Rng;
    use crate::units::{KG_PER_LB, PA_PER_PSI};
    use crate::{rk4_step, Plant};

    fn random_q(rng: &mut Rng) -> SVector<f64, JOINTS> {
        SVector::from_fn(|_, _| rng.uniform_in(-2.0, 2.0))
    }

    /// The rigid arm alone, unactuated and undamped: q̈ = M⁻¹(−C q̇ − g).
    struct BareArm(SerialChain<JOINTS>);
    impl Plant<8, 1> for BareArm {
        fn derivative(
            &self,
            _t: f64,
            x: &SVector<f64, 8>,
            _u: &SVector<f64, 1>,
        ) -> SVector<f64, 8> {
            let qd = x.fixed_rows::<4>(0).into_owned();
            let q = x.fixed_rows::<4>(4).into_owned();
            let qdd = self.0.forward_dynamics(&q, &qd, &SVector::zeros()).unwrap();
            let mut dx = SVector::<f64, 8>::zeros();
            dx.fixed_rows_mut::<4>(0).copy_from(&qdd);
            dx.fixed_rows_mut::<4>(4).copy_from(&qd);
            dx
        }
    }

    /// The plant's derivative and the controller's arm terms come from the closed form
    /// at every payload `set_payload` sets (so it follows the payload), and equal the
    /// general algorithms' on the same chain to rounding, end stops and friction
    /// included.
    #[test]
    fn the_closed_form_follows_the_payload_and_equals_the_general_algorithms() {
        let mut rng = Rng::new(21);
        let mut params = KingLouieParams::default();
        for j in &mut params.joints {
            j.friction = 0.3;
        }
        let mut arm = KingLouie::new(params);
        for payload in [0.0, 0.7, 3.0 * KG_PER_LB, 0.0] {
            arm.set_payload(payload);
            assert!(arm.closed_form.is_some(), "{payload}");
            assert_eq!(
                arm.closed_form,
                crate::yaw_planar::YawPlanarChain::from_chain(arm.chain())
            );
            let mut general = arm;
            general.closed_form = None;
            for _ in 0..50 {
                let x = SVector::<f64, STATES>::from_fn(|i, _| match i / JOINTS {
                    0 => rng.uniform_in(-3.0, 3.0),
                    1 => rng.uniform_in(-2.5, 2.5), // beyond the ±120° stops too
                    _ => rng.uniform_in(0.0, 20.0 * PA_PER_PSI),
                });
                let u = SVector::<f64, INPUTS>::from_fn(|_, _| rng.uniform_in(0.0, 140e3));
                let (a, b) = (arm.derivative(0.0, &x, &u), general.derivative(0.0, &x, &u));
                assert!(a.iter().all(|v| v.is_finite()), "{a}");
                assert!((a - b).amax() <= 1e-11 * b.amax(), "{a} {b}");
                let (ta, tb) = (arm.terms(&x), general.terms(&x));
                for (p, q) in [(ta.m, tb.m), (ta.minv, tb.minv), (ta.c, tb.c)] {
                    assert!((p - q).amax() <= 1e-12 * q.amax().max(1.0), "{p} {q}");
                }
                assert!((ta.g - tb.g).amax() <= 1e-12 * tb.g.amax(), "{}", ta.g);
            }
        }
    }

    #[test]
    fn mass_matrix_is_symmetric_positive_definite_and_crba_equals_rnea() {
        let arm = KingLouie::default();
        let chain = arm.chain();
        let mut rng = Rng::new(1);
        for _ in 0..50 {
            let q = random_q(&mut rng);
            let m = chain.mass_matrix(&q);
            assert!((m - m.transpose()).abs().max() < 1e-14);
            assert!(m.symmetric_eigenvalues().min() > 1e-4);
            for j in 0..JOINTS {
                let mut e = SVector::<f64, JOINTS>::zeros();
                e[j] = 1.0;
                let col = chain.inverse_dynamics(&q, &SVector::zeros(), &e, false);
                assert!((col - m.column(j)).abs().max() < 1e-12, "column {j}");
            }
        }
    }

    #[test]
    fn mass_matrix_matches_the_jacobian_energy_sum() {
        // M = Σ m Jᵥᵀ Jᵥ + J_ωᵀ R I Rᵀ J_ω, a third route to M.
        let arm = KingLouie::default();
        let chain = arm.chain();
        let q = SVector::from([0.3, -0.7, 1.1, 0.4]);
        let poses = chain.poses(&q);
        let mut m = SMatrix::<f64, 4, 4>::zeros();
        for i in 0..JOINTS {
            let l = &chain.links[i];
            let jv = chain.point_jacobian(&q, i, &l.com);
            let mut jw = SMatrix::<f64, 3, 4>::zeros();
            for j in 0..=i {
                jw.set_column(j, &(poses.rotation[j] * chain.joints[j].axis));
            }
            let r = poses.rotation[i];
            m += jv.transpose() * jv * l.mass + jw.transpose() * r * l.inertia * r.transpose() * jw;
        }
        assert!((m - chain.mass_matrix(&q)).abs().max() < 1e-12);
    }

    /// The exact partials of M equal central differences of the CRBA (h = 1e-6, whose
    /// own error is ≈ 1e-11 of M), and C q̇ from them equals Newton–Euler's Coriolis
    /// torque to rounding, with 3 lb in the gripper.
    #[test]
    fn mass_matrix_partials_are_the_difference_quotients_and_give_rneas_coriolis() {
        let mut arm = KingLouie::default();
        arm.set_payload(3.0 * 0.453_592_37);
        let chain = arm.chain();
        let mut rng = Rng::new(5);
        for _ in 0..20 {
            let q = random_q(&mut rng);
            let qd = random_q(&mut rng);
            let d = chain.mass_matrix_partials(&q);
            let scale = chain.mass_matrix(&q).abs().max();
            for (k, dk) in d.iter().enumerate() {
                let (mut qp, mut qm) = (q, q);
                qp[k] += 1e-6;
                qm[k] -= 1e-6;
                let fd = (chain.mass_matrix(&qp) - chain.mass_matrix(&qm)) / 2e-6;
                assert!((dk - fd).abs().max() < 1e-8 * scale, "∂M/∂q_{k}");
            }
            let c = chain.coriolis_matrix(&q, &qd);
            let rnea = chain.coriolis_torque(&q, &qd);
            assert!((c * qd - rnea).abs().max() < 1e-12 * rnea.abs().max().max(1e-3));
        }
    }

    /// The exact gravity slopes equal central differences of Newton–Euler's gravity
    /// torque (step 1e-5 rad, truncation error below 1e-9 of g), with 3 lb held.
    #[test]
    fn gravity_slopes_are_the_difference_quotients() {
        let mut arm = KingLouie::default();
        arm.set_payload(3.0 * 0.453_592_37);
        let mut rng = Rng::new(6);
        for _ in 0..20 {
            let q = random_q(&mut rng);
            let mut x = SVector::<f64, STATES>::zeros();
            x.fixed_rows_mut::<JOINTS>(JOINTS).copy_from(&q);
            let slopes = arm.gravity_slopes(&x);
            let scale = arm.chain().gravity(&q).abs().max().max(1.0);
            for i in 0..JOINTS {
                let (mut up, mut down) = (q, q);
                up[i] += 1e-5;
                down[i] -= 1e-5;
                let fd = (arm.chain().gravity(&up)[i] - arm.chain().gravity(&down)[i]) / 2e-5;
                assert!(
                    (slopes[i] - fd).abs() < 1e-8 * scale,
                    "joint {i}: {} vs {fd}",
                    slopes[i]
                );
            }
        }
    }

    #[test]
    fn mdot_minus_two_c_is_skew_and_c_qdot_matches_rnea() {
        let arm = KingLouie::default();
        let chain = arm.chain();
        let mut rng = Rng::new(2);
        for _ in 0..20 {
            let q = random_q(&mut rng);
            let qd = random_q(&mut rng);
            let c = chain.coriolis_matrix(&q, &qd);
            let h = 1e-6;
            let mdot =
                (chain.mass_matrix(&(q + qd * h)) - chain.mass_matrix(&(q - qd * h))) / (2.0 * h);
            let n = mdot - c * 2.0;
            let scale = mdot.abs().max().max(1e-3);
            assert!(
                (n + n.transpose()).abs().max() < 1e-7 * scale,
                "Ṁ − 2C not skew"
            );
            let rnea = chain.coriolis_torque(&q, &qd);
            assert!((c * qd - rnea).abs().max() < 1e-7 * rnea.abs().max().max(1e-3));
        }
    }

    #[test]
    fn gravity_is_the_gradient_of_potential_energy() {
        let arm = KingLouie::default();
        let chain = arm.chain();
        let mut rng = Rng::new(3);
        for _ in 0..20 {
            let q = random_q(&mut rng);
            let g = chain.gravity(&q);
            let h = 1e-6;
            for i in 0..JOINTS {
                let (mut qp, mut qm) = (q, q);
                qp[i] += h;
                qm[i] -= h;
                let fd = (chain.potential_energy(&qp) - chain.potential_energy(&qm)) / (2.0 * h);
                assert!((fd - g[i]).abs() < 1e-7, "joint {i}: {fd} vs {}", g[i]);
            }
        }
        // Joint 1 turns about the vertical: gravity never loads it. Joints 2–4 are
        // loaded in the horizontal pose.
        let g0 = chain.gravity(&SVector::zeros());
        assert!(g0[0].abs() < 1e-12);
        assert!(g0[1] > 5.0 && g0[2] > 2.0 && g0[3] > 0.1, "{g0:?}");
    }

    #[test]
    fn unactuated_undamped_arm_keeps_its_energy_under_rk4() {
        let arm = BareArm(*KingLouie::default().chain());
        let mut x = SVector::<f64, 8>::zeros();
        x.fixed_rows_mut::<4>(0)
            .copy_from(&SVector::from([1.0, -0.5, 0.8, 1.5]));
        x.fixed_rows_mut::<4>(4)
            .copy_from(&SVector::from([0.0, 0.3, -0.4, 0.2]));
        let energy = |x: &SVector<f64, 8>| {
            let qd = x.fixed_rows::<4>(0).into_owned();
            let q = x.fixed_rows::<4>(4).into_owned();
            arm.0.kinetic_energy(&q, &qd) + arm.0.potential_energy(&q)
        };
        let e0 = energy(&x);
        let h = 1e-3;
        let mut worst: f64 = 0.0;
        for k in 0..10_000 {
            x = rk4_step(&arm, k as f64 * h, &x, &SVector::zeros(), h);
            worst = worst.max((energy(&x) - e0).abs());
        }
        // The arm swings through its whole range (a chaotic triple pendulum) with about
        // 4 J of energy; RK4's local error O(h⁵) keeps it within 2e-5 J (5 ppm) over
        // 10 s at h = 1 ms (measured: 4.5e-6 J).
        assert!(e0.abs() > 1.0);
        assert!(worst < 2e-5, "energy drifted by {worst} J");
    }

    #[test]
    fn a_payload_changes_m_and_g_as_the_point_mass_predicts() {
        let mut arm = KingLouie::default();
        let mut rng = Rng::new(4);
        let m = 3.0 * KG_PER_LB;
        for _ in 0..20 {
            let q = random_q(&mut rng);
            arm.set_payload(0.0);
            let (m0, g0) = (arm.chain().mass_matrix(&q), arm.chain().gravity(&q));
            arm.set_payload(m);
            let (m1, g1) = (arm.chain().mass_matrix(&q), arm.chain().gravity(&q));
            let jp = arm
                .chain()
                .point_jacobian(&q, 3, &arm.params().end_effector);
            let gravity = arm.chain().gravity;
            assert!((m1 - m0 - jp.transpose() * jp * m).abs().max() < 1e-12);
            assert!((g1 - g0 + jp.transpose() * gravity * m).abs().max() < 1e-12);
        }
        arm.set_payload(0.0);
        assert_eq!(*arm.chain(), arm.params().chain);
    }

    #[test]
    fn paper_form_equals_the_truth_model() {
        let mut arm = KingLouie::default();
        arm.set_payload(1.0);
        let mut rng = Rng::new(5);
        for _ in 0..10 {
            let x = SVector::<f64, STATES>::from_fn(|k, _| match k / JOINTS {
                0 => rng.uniform_in(-1.0, 1.0),
                1 => rng.uniform_in(-1.5, 1.5),
                _ => rng.uniform_in(0.0, 20.0) * PA_PER_PSI,
            });
            let u = SVector::<f64, INPUTS>::from_fn(|_, _| rng.uniform_in(0.0, 20.0) * PA_PER_PSI);
            let f = arm.derivative(0.0, &x, &u);
            let pf = arm.paper_form(&x).eval(&x, &u);
            assert!((f - pf).abs().max() < 1e-6, "{}", (f - pf).abs().max());
        }
    }

    #[test]
    fn gravity_sags_the_unpressurised_arm_and_pressure_lifts_it() {
        let arm = KingLouie::default();
        let mut x = SVector::<f64, STATES>::zeros();
        let u0 = SVector::<f64, INPUTS>::zeros();
        for k in 0..5000 {
            x = rk4_step(&arm, k as f64 * 1e-3, &x, &u0, 1e-3);
        }
        let sag = split_state(&x)[1];
        assert!(sag[1] < -0.2 && sag[2] < 0.0, "{sag:?}");
        let mut u = u0;
        u[1] = 15.0 * PA_PER_PSI; // joint 2, + chamber
        let mut y = x;
        for k in 0..5000 {
            y = rk4_step(&arm, k as f64 * 1e-3, &y, &u, 1e-3);
        }
        assert!(split_state(&y)[1][1] > sag[1] + 0.2);
    }

    /// Reads `name="…"` attribute values as numbers.
    fn attr(line: &str, name: &str) -> Vec<f64> {
        let key = format!("{name}=\"");
        let start = line.find(&key).unwrap() + key.len();
        let end = start + line[start..].find('"').unwrap();
        line[start..end]
            .split_whitespace()
            .map(|v| v.parse().unwrap())
            .collect()
    }

    #[test]
    fn urdf_round_trips_the_kinematics_and_masses() {
        let mut arm = KingLouie::default();
        arm.set_payload(0.5);
        let mut text = String::new();
        arm.write_urdf(&mut text).unwrap();
        assert_eq!(text.matches("type=\"revolute\"").count(), 4);
        // Rebuild the chain's kinematics from the joint origins, rpy and axes alone.
        let lines: Vec<&str> = text.lines().collect();
        let mut frames = Vec::new();
        let mut masses = Vec::new();
        for (k, line) in lines.iter().enumerate() {
            if line.contains("<mass ") {
                masses.push(attr(line, "value")[0]);
            }
            if line.contains("type=\"revolute\"") {
                let origin = lines[k + 3];
                let axis = lines[k + 4];
                frames.push((attr(origin, "xyz"), attr(origin, "rpy"), attr(axis, "xyz")));
            }
        }
        let total: f64 = masses.iter().sum();
        assert!((total - (2.3 + 0.5)).abs() < 1e-12);
        let q = SVector::from([0.4, -0.3, 0.9, -1.2]);
        let (mut r, mut p) = (Matrix3::identity(), Vector3::zeros());
        for (i, (xyz, rpy, axis)) in frames.iter().enumerate() {
            let rot = axis_angle(&Vector3::z(), rpy[2])
                * axis_angle(&Vector3::y(), rpy[1])
                * axis_angle(&Vector3::x(), rpy[0]);
            p += r * Vector3::new(xyz[0], xyz[1], xyz[2]);
            r = r * rot * axis_angle(&Vector3::new(axis[0], axis[1], axis[2]), q[i]);
        }
        let ee = p + r * arm.params().end_effector;
        assert!((ee - arm.end_effector_position(&q)).norm() < 1e-12);
    }

    #[test]
    fn torque_level_splits_keep_the_joint_torque_balance() {
        let arm = KingLouie::default();
        let mut x = SVector::<f64, STATES>::zeros();
        for i in 0..JOINTS {
            x[i] = 0.3 - 0.2 * i as f64;
            x[JOINTS + i] = -0.4 + 0.25 * i as f64;
            x[2 * JOINTS + i] = (6.0 + i as f64) * PA_PER_PSI;
            x[3 * JOINTS + i] = (9.0 - i as f64) * PA_PER_PSI;
        }
        let u = SVector::<f64, INPUTS>::from_fn(|k, _| (4.0 + k as f64) * PA_PER_PSI);
        let qdd = arm
            .derivative(0.0, &x, &u)
            .fixed_rows::<JOINTS>(0)
            .into_owned();
        let q = x.fixed_rows::<JOINTS>(JOINTS).into_owned();
        let m = arm.chain().mass_matrix(&q);
        let mq = m * qdd;
        let full = arm.coupling_form(&x, CouplingSplit::Torque).eval(&x, &u);
        let quasi = arm
            .coupling_form(&x, CouplingSplit::QuasiStatic)
            .eval(&x, &u);
        for i in 0..JOINTS {
            // Torque: exact at x. QuasiStatic: q̈_i = (M q̈)_i / M_ii.
            assert!(
                (full[i] - qdd[i]).abs() <= 1e-6 * (1.0 + qdd[i].abs()),
                "{i}"
            );
            let want = mq[i] / m[(i, i)];
            assert!((quasi[i] - want).abs() <= 1e-6 * (1.0 + want.abs()), "{i}");
            // Joint 1 (about the vertical) has no inertial coupling to drop.
            if i > 0 {
                assert!(
                    (quasi[i] - qdd[i]).abs() > 1e-3,
                    "{i}: the coupling is dropped"
                );
            }
            // Each joint's row only reads its own states.
            for col in 0..STATES {
                if col % JOINTS != i {
                    assert_eq!(
                        arm.coupling_form(&x, CouplingSplit::QuasiStatic).a[(i, col)],
                        0.0
                    );
                }
            }
        }
        assert_eq!(
            arm.coupling_form(&x, CouplingSplit::Blocks),
            arm.paper_form(&x)
        );
    }
}
