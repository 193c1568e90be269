//! Coupling-Torque MPC (paper A Eq 6–7): one small MPC per joint of an arm.
//!
//! The arm's model at the current state is paper A's Eq 1–5 form
//! `ẋ = A(x) x + B u + g` with the state in blocks `[q̇ (4), q (4), p⁺ (4), p⁻ (4)]`
//! and the input `[p⁺_des (4), p⁻_des (4)]` (`softctl_plant::king_louie`). Joint `i`
//! owns the states `x_i = [q̇_i, q_i, p⁺_i, p⁻_i]` (indices `i, 4+i, 8+i, 12+i`) and
//! the inputs `[p⁺_des,i, p⁻_des,i]` (indices `i, 4+i`). Its prediction model is
//!
//! ```text
//! ẋ_i = A_ii x_i + B_ii u_i + d_i,     d_i = Σ_{j≠i} A_ij x_j + g_i      (Eq 6)
//! ```
//!
//! with `d_i`, the torque the other joints' motion and gravity exert, evaluated at the
//! current state and held over the horizon. Each joint is discretised by the exact
//! zero-order hold (`softctl_plant::zoh`) and the MRAC offset of Eq 7 (`−Ω_i`, in the
//! joint's state order, per sample) is added to the discrete drift:
//! `x_{k+1,i} = A_d x_{k,i} + B_d u_{k,i} + d_d,i + offset_i`.
//!
//! `B` of the paper form is block diagonal (a joint's valves fill only its own
//! chambers); input coupling between joints, if a model had any, is ignored.
//! Because `A(x)` changes with the state (the mass matrix and Coriolis terms), every
//! step re-discretises and re-condenses each joint's problem in place (no allocation)
//! and warm-starts its solver from the previous working set.
//!
//! # Re-condensing only when the model moved (optional)
//! Re-condensing (the Markov parameters, `H` and the solver's factor over the whole
//! horizon) is most of a step's work, and while the arm holds a pose each joint's
//! discrete model hardly moves from one tick to the next. With a tolerance `ε > 0`
//! ([`CouplingTorqueMpc::set_recondense_tolerance`]) a joint keeps the `A_d`, `B_d` it
//! was last condensed with while the new ones differ from them by at most `ε` times
//! their largest entry (`max |ΔA_d| ≤ ε max |A_d|`, the same for `B_d`); its drift
//! `d_i`, offset, state and setpoints are still this step's, so only the prediction's
//! linear part is up to `ε` stale. `ε = 0` (the default) re-condenses every step, as
//! Eq 6 reads.

use crate::error::{MpcError, SolveInfo, SolveStatus};
use crate::mpc::{Mpc, Preview};
use crate::problem::{Limits, LinearModel, Scaling, Weights};
use crate::settings::MpcSettings;
use nalgebra::{SMatrix, SVector};
use softctl_plant::{zoh, ContinuousAffine, DiscreteAffine};

/// Joints of the arm model (`softctl_plant::king_louie::JOINTS`).
pub const ARM_JOINTS: usize = 4;
/// States of the arm model.
pub const ARM_STATES: usize = 4 * ARM_JOINTS;
/// Inputs of the arm model.
pub const ARM_INPUTS: usize = 2 * ARM_JOINTS;

/// State indices of joint `i` in the arm state: `[q̇_i, q_i, p⁺_i, p⁻_i]`.
pub fn joint_states(i: usize) -> [usize; 4] {
    [i, ARM_JOINTS + i, 2 * ARM_JOINTS + i, 3 * ARM_JOINTS + i]
}

/// Input indices of joint `i` in the arm input: `[p⁺_des,i, p⁻_des,i]`.
pub fn joint_inputs(i: usize) -> [usize; 2] {
    [i, ARM_JOINTS + i]
}

/// Joint `i`'s continuous model (Eq 6): its own `4 × 4` and `4 × 2` blocks and the
/// coupling drift `d_i = Σ_{j≠i} A_ij x_j + g_i` at state `x`.
pub fn joint_model(
    arm: &ContinuousAffine<ARM_STATES, ARM_INPUTS>,
    x: &SVector<f64, ARM_STATES>,
    i: usize,
) -> ContinuousAffine<4, 2> {
    let s = joint_states(i);
    let u = joint_inputs(i);
    let a = SMatrix::<f64, 4, 4>::from_fn(|r, c| arm.a[(s[r], s[c])]);
    let b = SMatrix::<f64, 4, 2>::from_fn(|r, c| arm.b[(s[r], u[c])]);
    let d = SVector::<f64, 4>::from_fn(|r, _| {
        let mut v = arm.d[s[r]];
        for col in 0..ARM_STATES {
            if !s.contains(&col) {
                v += arm.a[(s[r], col)] * x[col];
            }
        }
        v
    });
    ContinuousAffine { a, b, d }
}

/// The joint's output: its angle.
pub fn joint_output() -> SMatrix<f64, 1, 4> {
    SMatrix::<f64, 1, 4>::new(0.0, 1.0, 0.0, 0.0)
}

/// One Coupling-Torque MPC step's result.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CoupledStep<const NJ: usize> {
    /// The arm's input: controlled joints from their MPCs, the others held at
    /// `u_prev`.
    pub u: SVector<f64, ARM_INPUTS>,
    /// Per controlled joint, in the order given at construction.
    pub info: [SolveInfo; NJ],
}

impl<const NJ: usize> CoupledStep<NJ> {
    /// `true` if every joint's solve was optimal.
    pub fn all_optimal(&self) -> bool {
        self.info.iter().all(|i| i.status.is_optimal())
    }
}

/// Coupling-Torque MPC over `NJ` joints of a 4-joint arm, horizon `N`, per-joint
/// capacities `NZ`, `NM` (see [`Mpc`]). King Louie's paper setup is joints 1–3
/// (0-based; the paper's links 2–4) with [`crate::JointMpc`]'s sizes.
#[derive(Clone, Debug)]
pub struct CouplingTorqueMpc<const NJ: usize, const N: usize, const NZ: usize, const NM: usize> {
    joints: [usize; NJ],
    dt: f64,
    mpcs: [Mpc<4, 2, 1, N, NZ, NM>; NJ],
    /// Relative change of a joint's `A_d`, `B_d` that re-condenses it (0: always).
    recondense_tolerance: f64,
    /// Each joint's `A_d`, `B_d` as last condensed (`None` after a failed condensing,
    /// so that the next step condenses again).
    condensed: [Option<(SMatrix<f64, 4, 4>, SMatrix<f64, 4, 2>)>; NJ],
    /// Re-condensings so far, all joints.
    recondensed: u64,
}

impl<const NJ: usize, const N: usize, const NZ: usize, const NM: usize>
    CouplingTorqueMpc<NJ, N, NZ, NM>
{
    /// Builds one MPC per joint in `joints` (distinct, each `< 4`) with sample time
    /// `dt`, from the arm model `arm` at state `x` (used for the initial condensing).
    /// `weights[k]` and `limits[k]` belong to `joints[k]`.
    pub fn new(
        joints: [usize; NJ],
        dt: f64,
        arm: &ContinuousAffine<ARM_STATES, ARM_INPUTS>,
        x: &SVector<f64, ARM_STATES>,
        weights: &[Weights<2, 1>; NJ],
        limits: &[Limits<2, 1>; NJ],
        scaling: &Scaling<2, 1>,
        settings: &MpcSettings,
    ) -> Result<Self, MpcError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(MpcError::InvalidSetting("dt must be finite and > 0"));
        }
        for (k, &j) in joints.iter().enumerate() {
            if j >= ARM_JOINTS || joints[..k].contains(&j) {
                return Err(MpcError::InvalidSetting("joints must be distinct and < 4"));
            }
        }
        let mut err = None;
        let discrete: [DiscreteAffine<4, 2>; NJ] =
            core::array::from_fn(|k| Self::joint_discrete(arm, x, joints[k], dt));
        let mpcs: [Option<Mpc<4, 2, 1, N, NZ, NM>>; NJ] = core::array::from_fn(|k| {
            let model = LinearModel::from_discrete(&discrete[k], joint_output());
            match Mpc::new(&model, &weights[k], &limits[k], scaling, settings) {
                Ok(m) => Some(m),
                Err(e) => {
                    err = Some(e);
                    None
                }
            }
        });
        if let Some(e) = err {
            return Err(e);
        }
        Ok(CouplingTorqueMpc {
            joints,
            dt,
            mpcs: mpcs.map(|m| m.expect("checked")),
            recondense_tolerance: 0.0,
            condensed: discrete.map(|d| Some((d.a, d.b))),
            recondensed: 0,
        })
    }

    /// Re-condenses a joint only when its discrete model moved by more than
    /// `tolerance` relative to the one it was last condensed with (see the module
    /// docs); 0 re-condenses every step. Finite and ≥ 0.
    pub fn set_recondense_tolerance(&mut self, tolerance: f64) -> Result<(), MpcError> {
        if !(tolerance.is_finite() && tolerance >= 0.0) {
            return Err(MpcError::InvalidSetting(
                "recondense tolerance must be finite and >= 0",
            ));
        }
        self.recondense_tolerance = tolerance;
        Ok(())
    }

    /// The tolerance of [`Self::set_recondense_tolerance`].
    pub fn recondense_tolerance(&self) -> f64 {
        self.recondense_tolerance
    }

    /// Joint re-condensings by [`Self::step`] / [`Self::step_discrete`] so far (one per
    /// joint and step with the tolerance 0, unless a model failed to condense).
    pub fn recondensed(&self) -> u64 {
        self.recondensed
    }

    /// `true` if joint `k`'s new model `d` is within the tolerance of the one it was
    /// last condensed with (never with the tolerance 0, nor for a non-finite model,
    /// which then reaches `set_model` and is reported).
    fn model_held(&self, k: usize, d: &DiscreteAffine<4, 2>) -> bool {
        let tol = self.recondense_tolerance;
        if tol == 0.0 || !(d.a.iter().chain(d.b.iter()).all(|v| v.is_finite())) {
            return false;
        }
        match &self.condensed[k] {
            Some((a, b)) => {
                (a - d.a).amax() <= tol * a.amax() && (b - d.b).amax() <= tol * b.amax()
            }
            None => false,
        }
    }

    /// Joint `joint`'s exact zero-order hold at sample `dt` from the arm model `arm` at
    /// state `x` (Eq 6's per-joint model, its coupling drift held).
    pub fn joint_discrete(
        arm: &ContinuousAffine<ARM_STATES, ARM_INPUTS>,
        x: &SVector<f64, ARM_STATES>,
        joint: usize,
        dt: f64,
    ) -> DiscreteAffine<4, 2> {
        zoh(&joint_model(arm, x, joint), dt)
    }

    /// The sample time the joints are discretised with, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// One control step from the arm model `arm` at the measured state `x`.
    ///
    /// `setpoints[k]` is joint `joints[k]`'s angle reference over the horizon,
    /// `offsets[k]` its Eq 7 offset `−Ω` (per sample, state order `[q̇, q, p⁺, p⁻]`;
    /// zero for nominal MPC). A joint whose model or data are not finite keeps its
    /// previous safe input and reports [`SolveStatus::NonFiniteInput`]; one whose
    /// re-condensed Hessian fails to factorise keeps it too and reports
    /// [`SolveStatus::BackendFailure`].
    pub fn step(
        &mut self,
        arm: &ContinuousAffine<ARM_STATES, ARM_INPUTS>,
        x: &SVector<f64, ARM_STATES>,
        u_prev: &SVector<f64, ARM_INPUTS>,
        setpoints: &[Preview<'_, SVector<f64, 1>, N>; NJ],
        offsets: &[SVector<f64, 4>; NJ],
    ) -> CoupledStep<NJ> {
        let models: [DiscreteAffine<4, 2>; NJ] =
            core::array::from_fn(|k| Self::joint_discrete(arm, x, self.joints[k], self.dt));
        self.step_discrete(&models, x, u_prev, setpoints, offsets)
    }

    /// [`Self::step`] with each joint's discrete model already computed (by
    /// [`Self::joint_discrete`] at this controller's [`Self::dt`]), so that a stack
    /// that also needs the joint's zero-order hold, e.g. for a one-step prediction,
    /// computes it once per tick.
    pub fn step_discrete(
        &mut self,
        models: &[DiscreteAffine<4, 2>; NJ],
        x: &SVector<f64, ARM_STATES>,
        u_prev: &SVector<f64, ARM_INPUTS>,
        setpoints: &[Preview<'_, SVector<f64, 1>, N>; NJ],
        offsets: &[SVector<f64, 4>; NJ],
    ) -> CoupledStep<NJ> {
        let mut u = *u_prev;
        let mut info = [SolveInfo::default(); NJ];
        for k in 0..NJ {
            let j = self.joints[k];
            let model = LinearModel::from_discrete(&models[k], joint_output());
            let d = models[k].d;
            let ui = joint_inputs(j);
            let xi = SVector::<f64, 4>::from_fn(|r, _| x[joint_states(j)[r]]);
            let up = SVector::<f64, 2>::new(u_prev[ui[0]], u_prev[ui[1]]);
            let condensed = if self.model_held(k, &models[k]) {
                Ok(())
            } else {
                let r = self.mpcs[k].set_model(&model);
                self.condensed[k] = r.is_ok().then_some((models[k].a, models[k].b));
                self.recondensed += u64::from(r.is_ok());
                r
            };
            let mpc = &mut self.mpcs[k];
            let r = match condensed {
                Ok(()) => mpc.step(&xi, &up, setpoints[k], Preview::Held(d + offsets[k])),
                Err(e) => crate::mpc::StepResult {
                    u: *mpc.last_safe_input(),
                    info: SolveInfo {
                        status: match e {
                            MpcError::NonFiniteData(_) => SolveStatus::NonFiniteInput,
                            _ => SolveStatus::BackendFailure,
                        },
                        iterations: 0,
                    },
                },
            };
            u[ui[0]] = r.u[0];
            u[ui[1]] = r.u[1];
            info[k] = r.info;
        }
        CoupledStep { u, info }
    }

    /// The controlled joints.
    pub fn joints(&self) -> &[usize; NJ] {
        &self.joints
    }

    /// Joint `joints[k]`'s MPC.
    pub fn joint_mpc(&self, k: usize) -> &Mpc<4, 2, 1, N, NZ, NM> {
        &self.mpcs[k]
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::testutil::P_MAX;
    use nalgebra::Vector1;
    use softctl_plant::king_louie::KingLouie;
    use softctl_plant::Plant;

    pub(crate) fn joint_weights() -> Weights<2, 1> {
        Weights {
            q: SMatrix::from_element(100.0),
            q_terminal: Some(SMatrix::from_element(1000.0)),
            r: SMatrix::from_diagonal_element(1e-12),
            r_delta: SMatrix::from_diagonal_element(1e-9),
        }
    }

    pub(crate) fn joint_limits() -> Limits<2, 1> {
        Limits {
            u_min: SVector::zeros(),
            u_max: SVector::repeat(P_MAX),
            du_max: SVector::repeat(10_000.0),
            y_min: Vector1::new(-2.0944),
            y_max: Vector1::new(2.0944),
            soft_linear: 1e4,
            soft_quadratic: 1.0,
        }
    }

    pub(crate) fn arm_state(q: [f64; 4], qd: [f64; 4], p: f64) -> SVector<f64, 16> {
        SVector::from_fn(|i, _| match i / 4 {
            0 => qd[i % 4],
            1 => q[i % 4],
            _ => p,
        })
    }

    /// The joint decomposition reassembles the arm: for every joint, the joint's
    /// block model evaluated on its own states equals the arm's derivative rows.
    #[test]
    fn joint_models_reassemble_the_arm_derivative() {
        let arm = KingLouie::default();
        let x = arm_state([0.1, 0.4, -0.3, 0.2], [0.5, -0.2, 0.3, -0.1], 40_000.0);
        let u = SVector::<f64, 8>::from_fn(|i, _| 20_000.0 + 5_000.0 * i as f64);
        let form = arm.paper_form(&x);
        let f = arm.derivative(0.0, &x, &u);
        let full = form.eval(&x, &u);
        for i in 0..4 {
            let jm = joint_model(&form, &x, i);
            let s = joint_states(i);
            let ui = joint_inputs(i);
            let xi = SVector::<f64, 4>::from_fn(|r, _| x[s[r]]);
            let v = jm.eval(&xi, &SVector::<f64, 2>::new(u[ui[0]], u[ui[1]]));
            for r in 0..4 {
                assert!(
                    (v[r] - full[s[r]]).abs() <= 1e-9 * (1.0 + full[s[r]].abs()),
                    "joint {i} row {r}"
                );
                assert!(
                    (v[r] - f[s[r]]).abs() <= 1e-6 * (1.0 + f[s[r]].abs()),
                    "joint {i} row {r}"
                );
            }
            // The coupling really couples: d_i differs from the joint's own gravity term.
            if i > 0 {
                assert!((jm.d[0] - form.d[s[0]]).abs() > 1e-6);
            }
        }
    }

    /// Each joint's step is exactly the step of a plain [`Mpc`] on that joint's
    /// zero-order-hold model with drift `d_i + offset_i`; the uncontrolled joint's
    /// inputs are held; limits hold over a closed-loop run on the truth model.
    #[test]
    fn joint_steps_equal_plain_mpc_steps_and_respect_limits() {
        let arm = KingLouie::default();
        let dt = 0.05;
        let mut x = arm_state([0.0; 4], [0.0; 4], 30_000.0);
        let mut u = SVector::<f64, 8>::from_fn(|i, _| 25_000.0 + 1_000.0 * i as f64);
        let form = arm.paper_form(&x);
        let (w, l, sc) = (
            [joint_weights(); 3],
            [joint_limits(); 3],
            Scaling::inputs(1000.0),
        );
        let settings = MpcSettings::default();
        let mut ct = CouplingTorqueMpc::<3, 10, 21, 38>::new(
            [1, 2, 3],
            dt,
            &form,
            &x,
            &w,
            &l,
            &sc,
            &settings,
        )
        .unwrap();
        let targets = [0.3, -0.2, 0.25];
        let offsets = [
            SVector::<f64, 4>::new(0.01, 0.0, 0.0, 0.0),
            SVector::zeros(),
            SVector::<f64, 4>::new(-0.02, 0.001, 0.0, 0.0),
        ];
        for t in 0..120 {
            let form = arm.paper_form(&x);
            let sp = targets.map(|t| Preview::Held(Vector1::new(t)));
            let step = ct.step(&form, &x, &u, &sp, &offsets);
            assert!(step.all_optimal(), "t {t}: {:?}", step.info);
            assert_eq!((step.u[0], step.u[4]), (u[0], u[4]), "joint 0 is held");
            for a in 0..8 {
                assert!(step.u[a] >= 0.0 && step.u[a] <= P_MAX);
                assert!((step.u[a] - u[a]).abs() <= 10_000.0 * (1.0 + 1e-12));
            }
            if t % 40 == 0 {
                for (k, j) in [1usize, 2, 3].into_iter().enumerate() {
                    let dis = zoh(&joint_model(&form, &x, j), dt);
                    let model = LinearModel::from_discrete(&dis, joint_output());
                    let mut plain =
                        Mpc::<4, 2, 1, 10, 21, 38>::new(&model, &w[k], &l[k], &sc, &settings)
                            .unwrap();
                    let s = joint_states(j);
                    let xi = SVector::<f64, 4>::from_fn(|r, _| x[s[r]]);
                    let ui = joint_inputs(j);
                    let up = SVector::<f64, 2>::new(u[ui[0]], u[ui[1]]);
                    let r = plain.step(&xi, &up, sp[k], Preview::Held(dis.d + offsets[k]));
                    for a in 0..2 {
                        assert!(
                            (r.u[a] - step.u[ui[a]]).abs() <= 1e-6 * P_MAX,
                            "t {t} joint {j}"
                        );
                    }
                    // Without the offset the prediction differs: the offset is used.
                    let with = plain.predicted_output(10)[0];
                    plain.step(&xi, &up, sp[k], Preview::Held(dis.d));
                    let without = plain.predicted_output(10)[0];
                    assert_eq!(
                        (with - without).abs() > 1e-6,
                        offsets[k].amax() > 0.0,
                        "joint {j}"
                    );
                }
            }
            u = step.u;
            x = softctl_plant::simulate_hold(&arm, 0.0, &x, &u, dt, 50);
            assert!(x.iter().all(|v| v.is_finite()));
        }
    }

    /// With a tolerance no model change reaches, every step uses the model of
    /// construction: each joint's step equals a plain [`Mpc`] condensed once at the
    /// start and given this step's drift. With the tolerance 0 every step re-condenses;
    /// in between some steps do, and the inputs stay near the exact ones.
    #[test]
    fn held_models_are_the_ones_last_condensed() {
        let arm = KingLouie::default();
        let dt = 0.01;
        let x0 = arm_state([0.0; 4], [0.0; 4], 30_000.0);
        let u0 = SVector::<f64, 8>::from_fn(|i, _| 25_000.0 + 1_000.0 * i as f64);
        let (w, l, sc) = (
            [joint_weights(); 3],
            [joint_limits(); 3],
            Scaling::inputs(1000.0),
        );
        let settings = MpcSettings::default();
        let form0 = arm.paper_form(&x0);
        let build = || {
            CouplingTorqueMpc::<3, 10, 21, 38>::new(
                [1, 2, 3],
                dt,
                &form0,
                &x0,
                &w,
                &l,
                &sc,
                &settings,
            )
            .unwrap()
        };
        let (mut exact, mut loose, mut frozen) = (build(), build(), build());
        assert!(loose.set_recondense_tolerance(-1.0).is_err());
        assert!(loose.set_recondense_tolerance(f64::NAN).is_err());
        loose.set_recondense_tolerance(1e-3).unwrap();
        frozen.set_recondense_tolerance(1e9).unwrap();
        let mut plain: [Mpc<4, 2, 1, 10, 21, 38>; 3] = core::array::from_fn(|k| {
            let dis = CouplingTorqueMpc::<3, 10, 21, 38>::joint_discrete(&form0, &x0, k + 1, dt);
            let model = LinearModel::from_discrete(&dis, joint_output());
            Mpc::new(&model, &w[k], &l[k], &sc, &settings).unwrap()
        });
        let (mut x, mut u) = (x0, u0);
        let mut largest_gap: f64 = 0.0;
        let steps = 150;
        for t in 0..steps {
            let form = arm.paper_form(&x);
            let target = if t < 50 { 0.0 } else { 0.3 };
            let sp = [Preview::Held(Vector1::new(target)); 3];
            let offsets = [SVector::<f64, 4>::zeros(); 3];
            let e = exact.step(&form, &x, &u, &sp, &offsets);
            let o = loose.step(&form, &x, &u, &sp, &offsets);
            let f = frozen.step(&form, &x, &u, &sp, &offsets);
            for (k, j) in [1usize, 2, 3].into_iter().enumerate() {
                let dis = CouplingTorqueMpc::<3, 10, 21, 38>::joint_discrete(&form, &x, j, dt);
                let s = joint_states(j);
                let xi = SVector::<f64, 4>::from_fn(|r, _| x[s[r]]);
                let ui = joint_inputs(j);
                let up = SVector::<f64, 2>::new(u[ui[0]], u[ui[1]]);
                let r = plain[k].step(&xi, &up, sp[k], Preview::Held(dis.d));
                assert_eq!(
                    (r.u[0], r.u[1]),
                    (f.u[ui[0]], f.u[ui[1]]),
                    "t {t} joint {j}"
                );
                for a in 0..2 {
                    largest_gap = largest_gap.max((o.u[ui[a]] - e.u[ui[a]]).abs());
                }
            }
            u = e.u;
            x = softctl_plant::simulate_hold(&arm, 0.0, &x, &u, dt, 10);
        }
        assert_eq!(exact.recondensed(), 3 * steps as u64);
        assert_eq!(frozen.recondensed(), 0);
        let some = loose.recondensed();
        assert!(some > 0 && some < 3 * steps as u64, "{some}");
        assert!(
            largest_gap > 0.0 && largest_gap < 0.02 * P_MAX,
            "{largest_gap}"
        );
    }
}
