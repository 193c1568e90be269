//! Paper B's controllers of the compliant ankle rehabilitation robot (CARR): four SISO
//! loops, one per muscle, each PID, ILC (Eq 13) or MPC on the PSO-identified Eq 8 model
//! (Eq 11–12).
//!
//! The setpoint of muscle `i` is the scaled length of the inverse kinematics of the
//! desired angles; its measurement is the scaled length of the measured angles.
//!
//! ```text
//! MPC  (Eq 11–12): min Σ_{k=1..T} q (x_k − s_k)² + r Δu_k²,  q = 1, r = 20, T = 10,
//!                  setpoint preview over the horizon, 0 ≤ U ≤ 10 V
//!      model: Eq 8 in deviations (ZOH at dt) + a constant input disturbance ŵ,
//!             estimated with [x̃, ẋ̃] by a steady-state Kalman filter (offset-free MPC)
//! PID  (ISA):      U = U_op + K_c (e + 1/T_i ∫e + T_d ė),   e = s − x
//! ILC  (Eq 13):    u_{j+1}(t) = u_j(t) + p e_j(t),  p = 20, u₀ = U_op
//! ```
//!
//! The reference has two channels, the desired angles `(θ_x, θ_y)` in rad; the MPC
//! previews them over its horizon.

use crate::controller::{Controller, Reference, Telemetry};
use crate::estimate::InputDisturbanceObserver;
use crate::ilc::{Ilc, IlcSettings, QFilter};
use crate::pid::{AntiWindup, IsaGains, Pid, PidSettings};
use crate::stacks::grub::StackError;
use nalgebra::{SMatrix, SVector, Vector1, Vector2};
use softctl_mpc::{
    ActiveSetSettings, AnkleMpc, Limits, LinearModel, MpcSettings, Preview, Scaling, Weights,
};
use softctl_plant::carr::{Carr, LengthScale, MUSCLES};
use softctl_plant::pam_linear::PamLinear;

/// Measurements: the encoder angles `(θ_x, θ_y)`.
pub const NY: usize = 2;
/// Inputs: the four regulator voltages.
pub const NU: usize = MUSCLES;
/// Reference channels: the desired angles.
pub const NR: usize = 2;
/// The MPC's horizon T (paper B: 10 steps).
pub const HORIZON: usize = 10;

/// Operating point of every muscle's regulator, V (assumed: mid-range of the 0–10 V
/// command, so that the paper's ±2 V excitation and the controllers' moves stay inside
/// it; paper B gives no offset).
pub const OPERATING_VOLTAGE: f64 = 5.0;

/// The scaled lengths of the four muscles at angles `theta` (NaN in, NaN out).
pub fn scaled_lengths(carr: &Carr, scale: &LengthScale, theta: &Vector2<f64>) -> [f64; MUSCLES] {
    let l = carr.params.geometry.lengths(theta);
    l.map(|l| scale.scale(l))
}

/// The per-muscle controller.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum MuscleControl {
    /// ISA PID with these gains (V per scaled length unit), started bumplessly at
    /// [`OPERATING_VOLTAGE`].
    Pid(IsaGains),
    /// P-type ILC with learning gain `p` (V per scaled length unit), `u₀ =`
    /// [`OPERATING_VOLTAGE`], one iteration per buffer length.
    Ilc {
        /// The learning gain p (paper B: 20).
        gain: f64,
    },
    /// MPC on each muscle's Eq 8 model (in deviations around the operating point).
    Mpc {
        /// Eq 8 model of each muscle (single: the same four; dual: upper, upper, lower,
        /// lower).
        models: [PamLinear; MUSCLES],
        /// Output weight q (paper B: 1).
        q: f64,
        /// Input-rate weight r (paper B: 20).
        r: f64,
        /// The solver's budget of working-set changes per step (see
        /// `softctl_mpc::ActiveSetSettings::max_iter`; default 500).
        max_iter: u32,
    },
}

/// Settings of [`CarrStack`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CarrSettings {
    /// The robot's kinematics (the controller turns angles into muscle lengths).
    pub carr: Carr,
    /// The scaled-length map.
    pub scale: LengthScale,
    /// Sample time, s.
    pub dt: f64,
    /// Scaled lengths at the operating point's equilibrium.
    pub length_op: [f64; MUSCLES],
    /// The per-muscle controller.
    pub control: MuscleControl,
}

impl MuscleControl {
    /// MPC on `models` with weights `q`, `r` and the solver's default iteration budget.
    pub fn mpc(models: [PamLinear; MUSCLES], q: f64, r: f64) -> Self {
        MuscleControl::Mpc {
            models,
            q,
            r,
            max_iter: ActiveSetSettings::default().max_iter,
        }
    }
}

/// One muscle's MPC.
#[derive(Clone, Debug)]
struct MuscleMpc {
    mpc: AnkleMpc,
    b: Vector2<f64>,
    observer: InputDisturbanceObserver,
}

// No heap in a control path: the stack is as large as its largest loop (four MPCs),
// as a firmware would reserve it statically.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug)]
enum Loops<S> {
    Pid([Pid; MUSCLES]),
    Ilc([Ilc<S>; MUSCLES]),
    Mpc([MuscleMpc; MUSCLES]),
}

/// What the CARR stack reports each tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CarrStatus {
    /// Setpoint scaled lengths of the four muscles.
    pub setpoint_length: [f64; MUSCLES],
    /// Measured scaled lengths of the four muscles.
    pub measured_length: [f64; MUSCLES],
    /// QP iterations of the four MPCs together (0 for PID and ILC).
    pub iterations: u32,
    /// Whether every MPC's solve ended optimal.
    pub optimal: bool,
}

impl Telemetry for CarrStatus {
    const FIELDS: &'static [(&'static str, &'static str)] = &[
        ("setpoint_length1", "setpoint scaled length of PAM 1, 0–10"),
        ("setpoint_length2", "setpoint scaled length of PAM 2, 0–10"),
        ("setpoint_length3", "setpoint scaled length of PAM 3, 0–10"),
        ("setpoint_length4", "setpoint scaled length of PAM 4, 0–10"),
        ("measured_length1", "measured scaled length of PAM 1, 0–10"),
        ("measured_length2", "measured scaled length of PAM 2, 0–10"),
        ("measured_length3", "measured scaled length of PAM 3, 0–10"),
        ("measured_length4", "measured scaled length of PAM 4, 0–10"),
        (
            "solver_iterations",
            "QP iterations of the four MPCs this tick",
        ),
        ("solver_optimal", "1 if every solve ended optimal, else 0"),
    ];

    fn values(&self, out: &mut [f64]) {
        out[..MUSCLES].copy_from_slice(&self.setpoint_length);
        out[MUSCLES..2 * MUSCLES].copy_from_slice(&self.measured_length);
        out[2 * MUSCLES] = self.iterations as f64;
        out[2 * MUSCLES + 1] = if self.optimal { 1.0 } else { 0.0 };
    }

    fn solved(&self) -> bool {
        self.optimal
    }
}

/// The four muscles' controllers with the kinematics that turn angles into setpoint
/// and measured lengths. `S` is the ILC's buffer type (any owned or borrowed
/// `[f64]`, e.g. `&mut [f64]` on a microcontroller, `Vec<f64>` on a host); the other
/// loops ignore it.
#[derive(Clone, Debug)]
pub struct CarrStack<S> {
    settings: CarrSettings,
    loops: Loops<S>,
    /// The last applied voltages.
    u_last: [f64; MUSCLES],
}

fn build_pid(gains: IsaGains, dt: f64) -> Result<Pid, StackError> {
    let mut pid = Pid::new(PidSettings {
        gains,
        dt,
        output_min: 0.0,
        output_max: 10.0,
        derivative_on_measurement: true,
        anti_windup: AntiWindup::BackCalculation {
            tracking_time: None,
        },
        ..PidSettings::default()
    })?;
    // Bumpless start at the operating point.
    pid.set_integral(OPERATING_VOLTAGE);
    Ok(pid)
}

fn build_mpc(
    model: &PamLinear,
    q: f64,
    r: f64,
    max_iter: u32,
    dt: f64,
) -> Result<MuscleMpc, StackError> {
    let d = softctl_plant::zoh(&model.state_space(), dt);
    let linear = LinearModel {
        a: d.a,
        b: d.b,
        c: SMatrix::<f64, 1, 2>::new(1.0, 0.0),
    };
    // Eq 11: q (y − s)² + r Δu², no weight on u itself.
    let weights = Weights::diagonal(Vector1::new(q), Vector1::new(0.0), Vector1::new(r));
    // The 0–10 V box, in deviations from the operating point.
    let limits = Limits::input_box(
        Vector1::new(-OPERATING_VOLTAGE),
        Vector1::new(10.0 - OPERATING_VOLTAGE),
    );
    let mpc = AnkleMpc::new(
        &linear,
        &weights,
        &limits,
        &Scaling::default(),
        &MpcSettings {
            solver: ActiveSetSettings::with_max_iter(max_iter),
            ..MpcSettings::default()
        },
    )?;
    let b = Vector2::new(d.b[(0, 0)], d.b[(1, 0)]);
    Ok(MuscleMpc {
        mpc,
        b,
        observer: InputDisturbanceObserver::new(&d.a, &b, dt),
    })
}

/// `[T; MUSCLES]` from a fallible constructor, the first error returned.
fn try_array<T>(
    mut f: impl FnMut(usize) -> Result<T, StackError>,
) -> Result<[T; MUSCLES], StackError> {
    let mut err = None;
    let items: [Option<T>; MUSCLES] = core::array::from_fn(|i| match f(i) {
        Ok(t) => Some(t),
        Err(e) => {
            err = Some(e);
            None
        }
    });
    if let Some(e) = err {
        return Err(e);
    }
    Ok(items.map(|t| t.expect("no error was recorded")))
}

impl<S: AsRef<[f64]> + AsMut<[f64]>> CarrStack<S> {
    /// The stack for `settings`. An ILC plays and learns in `ilc_buffers` (input and
    /// error of each muscle, one wavelength of samples each, the input filled with
    /// `u₀`); the other controllers take `None`.
    pub fn new(
        settings: &CarrSettings,
        ilc_buffers: Option<[(S, S); MUSCLES]>,
    ) -> Result<Self, StackError> {
        let dt = settings.dt;
        let loops = match settings.control {
            MuscleControl::Pid(gains) => Loops::Pid(try_array(|_| build_pid(gains, dt))?),
            MuscleControl::Ilc { gain } => {
                let buffers = ilc_buffers.ok_or(StackError::Adapt(crate::AdaptError::Empty))?;
                let mut buffers = buffers.map(Some);
                Loops::Ilc(try_array(|i| {
                    let (u, e) = buffers[i].take().expect("each buffer taken once");
                    Ok(Ilc::with_buffers(
                        u,
                        e,
                        IlcSettings {
                            gain,
                            lead: false,
                            q_filter: QFilter::None,
                            output_min: 0.0,
                            output_max: 10.0,
                        },
                    )?)
                })?)
            }
            MuscleControl::Mpc {
                models,
                q,
                r,
                max_iter,
            } => Loops::Mpc(try_array(|i| build_mpc(&models[i], q, r, max_iter, dt))?),
        };
        Ok(CarrStack {
            settings: *settings,
            loops,
            u_last: [OPERATING_VOLTAGE; MUSCLES],
        })
    }

    fn setpoints(&self, r: &dyn Reference<NR>, t: f64) -> [f64; MUSCLES] {
        scaled_lengths(&self.settings.carr, &self.settings.scale, &r.at(t))
    }
}

impl<S: AsRef<[f64]> + AsMut<[f64]>> Controller<NY, NU, NR> for CarrStack<S> {
    type Status = CarrStatus;

    /// One tick: measured angles `y` at time `t` → four voltages, always finite and in
    /// 0–10 V.
    fn step(
        &mut self,
        t: f64,
        y: &SVector<f64, NY>,
        r: &dyn Reference<NR>,
    ) -> (SVector<f64, NU>, CarrStatus) {
        let s = self.setpoints(r, t);
        let m = scaled_lengths(&self.settings.carr, &self.settings.scale, y);
        let (dt, op) = (self.settings.dt, self.settings.length_op);
        let mut u = [0.0; MUSCLES];
        let (mut iterations, mut optimal) = (0, true);
        match &mut self.loops {
            Loops::Pid(pids) => {
                for i in 0..MUSCLES {
                    u[i] = pids[i].step(s[i], m[i]).u;
                }
            }
            Loops::Ilc(ilcs) => {
                for i in 0..MUSCLES {
                    u[i] = ilcs[i].step(s[i], m[i]).u;
                }
            }
            Loops::Mpc(_) => {
                let preview: [[f64; MUSCLES]; HORIZON] =
                    core::array::from_fn(|k| self.setpoints(r, t + (k + 1) as f64 * dt));
                let Loops::Mpc(mpcs) = &mut self.loops else {
                    unreachable!("matched above")
                };
                for (i, c) in mpcs.iter_mut().enumerate() {
                    let u_prev = self.u_last[i] - OPERATING_VOLTAGE;
                    let est = c.observer.update(u_prev, m[i] - op[i]);
                    let sp: [Vector1<f64>; HORIZON] =
                        core::array::from_fn(|k| Vector1::new(preview[k][i] - op[i]));
                    let step = c.mpc.step(
                        &Vector2::new(est[0], est[1]),
                        &Vector1::new(u_prev),
                        Preview::Sequence(&sp),
                        Preview::Held(c.b * est[2]),
                    );
                    u[i] = step.u[0] + OPERATING_VOLTAGE;
                    iterations += step.info.iterations;
                    optimal &= step.info.status.is_optimal();
                }
            }
        }
        // Last line of defence: whatever a loop returned, a valve sees a finite voltage
        // inside its range (the last good one otherwise).
        for i in 0..MUSCLES {
            let v = u[i];
            u[i] = if v.is_finite() {
                v.clamp(0.0, 10.0)
            } else {
                self.u_last[i]
            };
        }
        self.u_last = u;
        (
            SVector::from(u),
            CarrStatus {
                setpoint_length: s,
                measured_length: m,
                iterations,
                optimal,
            },
        )
    }

    fn reset(&mut self) {
        let (dt, control) = (self.settings.dt, self.settings.control);
        match (&mut self.loops, control) {
            (Loops::Ilc(ilcs), _) => ilcs.iter_mut().for_each(|i| i.restart(OPERATING_VOLTAGE)),
            (Loops::Pid(p), MuscleControl::Pid(gains)) => {
                if let Ok(fresh) = try_array(|_| build_pid(gains, dt)) {
                    *p = fresh;
                }
            }
            (
                Loops::Mpc(m),
                MuscleControl::Mpc {
                    models,
                    q,
                    r,
                    max_iter,
                },
            ) => {
                if let Ok(fresh) = try_array(|i| build_mpc(&models[i], q, r, max_iter, dt)) {
                    *m = fresh;
                }
            }
            _ => {}
        }
        self.u_last = [OPERATING_VOLTAGE; MUSCLES];
    }
}
