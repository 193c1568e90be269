//! PID in ISA (standard) form, paper B's baseline.
//!
//! ```text
//! u = K_c ( e + 1/T_i ∫ e dt + T_d dD/dt ),    e = r − y
//! ```
//!
//! with the derivative filtered by a first-order lag of time constant `T_f = T_d / N`
//! and acting either on the error or on `−y` (derivative on measurement: no kick when
//! the setpoint steps).
//!
//! # Discretisation (sample time `h`)
//! - Proportional: `P_k = K_c e_k`.
//! - Derivative: backward Euler of `T_f Ḋ + D = K_c T_d ṡ` (`s = e` or `s = −y`),
//!   `D_k = T_f/(T_f + h) D_{k−1} + K_c T_d/(T_f + h) (s_k − s_{k−1})`; stable for every
//!   `T_d ≥ 0` and `N > 0` (Åström & Hägglund, *Advanced PID Control*, 2006, §3.5). On the
//!   first step after a reset `s_{k−1} = s_k`, so there is no initial kick.
//! - Integral: forward Euler, `I_{k+1} = I_k + K_c h/T_i e_k`, so `u_k` uses the errors up
//!   to `k − 1` in `I_k` plus `e_k` in `P_k`. `T_i = ∞` switches the integral off.
//! - Output: `v_k = P_k + I_k + D_k`, `u_k = clamp(v_k, u_min, u_max)`.
//!
//! # Anti-windup ([`AntiWindup`])
//! - `BackCalculation`: `I_{k+1} = I_k + K_c h/T_i e_k + h/T_t (u_k − v_k)`; while the
//!   output is limited the integral is pulled back towards the value that puts `v` on
//!   the limit, with tracking time `T_t` (default `√(T_i T_d)`, or `T_i` when `T_d = 0`:
//!   Åström & Hägglund's rule of thumb).
//! - `Conditional`: the integral is frozen while the output is limited and the error
//!   would drive it further into the limit (conditional integration / clamping).
//! - `None`: plain integration (winds up; kept for comparison).
//!
//! # Paper B's tuning
//! [`PAPER_B_TUNING`] holds the published `K_c = 20, T_i = 0.009, T_d = 0.00225`. The
//! paper does not give their units or the normalisation of its signals; read literally
//! (seconds) on Eq 8 with Table 2's single model and the input clipped to ±10 they give a
//! saturated limit cycle rather than tracking (see the workspace's REFERENCE.md), so a
//! simulation should retune and report both.

use crate::error::{require, AdaptError, StepStatus};

/// ISA-form gains.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct IsaGains {
    /// Controller gain `K_c` (output unit per error unit).
    pub kc: f64,
    /// Integral time `T_i` in seconds; `f64::INFINITY` switches the integral off.
    pub ti: f64,
    /// Derivative time `T_d` in seconds; `0` switches the derivative off.
    pub td: f64,
}

/// Paper B's PID tuning for each muscle (`K_c = 20, T_i = 0.009, T_d = 0.00225`), as
/// printed. Units unclear in the paper: see the module docs.
pub const PAPER_B_TUNING: IsaGains = IsaGains {
    kc: 20.0,
    ti: 0.009,
    td: 0.00225,
};

/// How the integral is kept from winding up while the output is limited.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum AntiWindup {
    /// No protection.
    None,
    /// Freeze the integral while limited and the error pushes further into the limit.
    Conditional,
    /// Back-calculation with tracking time `T_t` in seconds; `None` picks `√(T_i T_d)`
    /// (or `T_i` without derivative).
    BackCalculation {
        /// Tracking time `T_t`, seconds.
        tracking_time: Option<f64>,
    },
}

/// PID settings.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct PidSettings {
    /// ISA gains. Default: [`PAPER_B_TUNING`] (paper B).
    pub gains: IsaGains,
    /// Sample time `h`, seconds. Default 0.01 s (assumed: paper B gives no sample time;
    /// 100 Hz is the rate its identification data is treated at here).
    pub dt: f64,
    /// Derivative filter divisor `N` (`T_f = T_d/N`). Default 10 (assumed: the middle of
    /// the usual 8–20 range, Åström & Hägglund 2006).
    pub derivative_filter_n: f64,
    /// Differentiate `−y` instead of `e`. Default true (assumed: avoids a derivative
    /// kick at every setpoint change; paper B's setpoints are smooth so it barely matters).
    pub derivative_on_measurement: bool,
    /// Lower output limit. Default 0 V (paper B: the regulators take 0–10 V).
    pub output_min: f64,
    /// Upper output limit. Default 10 V (paper B: the regulators take 0–10 V).
    pub output_max: f64,
    /// Anti-windup scheme. Default back-calculation with the automatic `T_t` (assumed:
    /// Åström & Hägglund's recommendation).
    pub anti_windup: AntiWindup,
}

impl Default for PidSettings {
    fn default() -> Self {
        PidSettings {
            gains: PAPER_B_TUNING,
            dt: 0.01,
            derivative_filter_n: 10.0,
            derivative_on_measurement: true,
            output_min: 0.0,
            output_max: 10.0,
            anti_windup: AntiWindup::BackCalculation {
                tracking_time: None,
            },
        }
    }
}

impl PidSettings {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), AdaptError> {
        let g = &self.gains;
        require(g.kc.is_finite(), "gains.kc", "finite")?;
        require(
            g.ti > 0.0 && !g.ti.is_nan(),
            "gains.ti",
            "> 0 (∞ switches it off)",
        )?;
        require(
            g.td >= 0.0 && g.td.is_finite(),
            "gains.td",
            "finite and ≥ 0",
        )?;
        require(self.dt > 0.0 && self.dt.is_finite(), "dt", "finite and > 0")?;
        require(
            self.derivative_filter_n > 0.0 && self.derivative_filter_n.is_finite(),
            "derivative_filter_n",
            "finite and > 0",
        )?;
        require(
            !self.output_min.is_nan()
                && !self.output_max.is_nan()
                && self.output_min < self.output_max,
            "output_min",
            "below output_max",
        )?;
        if let AntiWindup::BackCalculation {
            tracking_time: Some(t),
        } = self.anti_windup
        {
            require(
                t > 0.0 && t.is_finite(),
                "anti_windup.tracking_time",
                "finite and > 0",
            )?;
        }
        Ok(())
    }
}

/// One PID step's result.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PidOutput {
    /// The (limited) control output.
    pub u: f64,
    /// Whether the inputs were used, held or the output was limited.
    pub status: StepStatus,
}

/// A discrete ISA PID (see the module docs). Holds three floats of state plus the last
/// output; `step` does not allocate.
#[derive(Clone, Debug, PartialEq)]
pub struct Pid {
    settings: PidSettings,
    /// Integral term `I_k`, output units.
    integral: f64,
    /// Filtered derivative term `D_{k−1}`, output units.
    derivative: f64,
    /// Last differentiated signal `s_{k−1}`; `None` right after a reset.
    last_s: Option<f64>,
    /// Last good output.
    last_u: f64,
    tracking_time: f64,
}

impl Pid {
    /// A controller at rest (zero integral, no derivative history).
    pub fn new(settings: PidSettings) -> Result<Self, AdaptError> {
        settings.validate()?;
        let g = settings.gains;
        let tracking_time = match settings.anti_windup {
            AntiWindup::BackCalculation {
                tracking_time: Some(t),
            } => t,
            _ if g.td > 0.0 && g.ti.is_finite() => libm::sqrt(g.ti * g.td),
            _ if g.ti.is_finite() => g.ti,
            _ => 1.0, // no integral: back-calculation has nothing to act on
        };
        Ok(Pid {
            settings,
            integral: 0.0,
            derivative: 0.0,
            last_s: None,
            last_u: settings.output_min.max(0.0).min(settings.output_max),
            tracking_time,
        })
    }

    /// The settings in force.
    pub fn settings(&self) -> &PidSettings {
        &self.settings
    }

    /// Clears the integral and the derivative history.
    pub fn reset(&mut self) {
        self.integral = 0.0;
        self.derivative = 0.0;
        self.last_s = None;
    }

    /// The integral term `I_k` (output units).
    pub fn integral(&self) -> f64 {
        self.integral
    }

    /// Sets the integral term, e.g. for a bumpless start at a known output.
    pub fn set_integral(&mut self, value: f64) {
        if value.is_finite() {
            self.integral = value;
        }
    }

    /// One sample: the output for `setpoint` and `measurement`. A NaN or infinite input
    /// leaves the state untouched and returns the last good output with
    /// [`StepStatus::HeldNonFinite`].
    pub fn step(&mut self, setpoint: f64, measurement: f64) -> PidOutput {
        if !setpoint.is_finite() || !measurement.is_finite() {
            return PidOutput {
                u: self.last_u,
                status: StepStatus::HeldNonFinite,
            };
        }
        let s = &self.settings;
        let g = s.gains;
        let h = s.dt;
        let e = setpoint - measurement;
        let p = g.kc * e;

        let sig = if s.derivative_on_measurement {
            -measurement
        } else {
            e
        };
        if g.td > 0.0 {
            let tf = g.td / s.derivative_filter_n;
            let prev = self.last_s.unwrap_or(sig);
            self.derivative =
                tf / (tf + h) * self.derivative + g.kc * g.td / (tf + h) * (sig - prev);
        }
        self.last_s = Some(sig);

        let v = p + self.integral + self.derivative;
        let u = v.clamp(s.output_min, s.output_max);
        let limited = u != v;

        if g.ti.is_finite() {
            let di = g.kc * h / g.ti * e;
            match s.anti_windup {
                AntiWindup::None => self.integral += di,
                AntiWindup::Conditional => {
                    let push = g.kc * e;
                    let deeper =
                        (v > s.output_max && push > 0.0) || (v < s.output_min && push < 0.0);
                    if !deeper {
                        self.integral += di;
                    }
                }
                AntiWindup::BackCalculation { .. } => {
                    self.integral += di + h / self.tracking_time * (u - v);
                }
            }
        }
        // A huge but finite error can still overflow: never let the state go non-finite.
        if !self.integral.is_finite() || !self.derivative.is_finite() || !u.is_finite() {
            self.reset();
            return PidOutput {
                u: self.last_u,
                status: StepStatus::HeldNonFinite,
            };
        }
        self.last_u = u;
        PidOutput {
            u,
            status: if limited {
                StepStatus::Saturated
            } else {
                StepStatus::Ok
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unlimited(gains: IsaGains, dt: f64) -> PidSettings {
        PidSettings {
            gains,
            dt,
            output_min: f64::NEG_INFINITY,
            output_max: f64::INFINITY,
            anti_windup: AntiWindup::None,
            ..PidSettings::default()
        }
    }

    /// Exact ZOH step of `τ ẏ = −y + K u` over `h`.
    fn lag_step(y: f64, u: f64, tau: f64, k: f64, h: f64) -> f64 {
        let a = (-h / tau).exp();
        a * y + (1.0 - a) * k * u
    }

    #[test]
    fn pi_on_first_order_lag_matches_the_analytic_closed_loop() {
        // Plant K/(τs + 1), PI with T_i = τ cancels the pole: L = K_c K/(T_i s), so the
        // closed loop is 1/(1 + s T_i/(K_c K)) and y(t) = 1 − exp(−t K_c K / T_i).
        let (tau, k, kc) = (0.5, 2.0, 1.5);
        let h = 1e-4;
        let mut pid = Pid::new(unlimited(
            IsaGains {
                kc,
                ti: tau,
                td: 0.0,
            },
            h,
        ))
        .unwrap();
        let mut y = 0.0;
        let mut worst: f64 = 0.0;
        for i in 1..=20_000 {
            let u = pid.step(1.0, y).u;
            y = lag_step(y, u, tau, k, h);
            let t = i as f64 * h;
            let exact = 1.0 - (-t * kc * k / tau).exp();
            worst = worst.max((y - exact).abs());
        }
        // Forward-Euler integral and a one-sample loop delay: error O(h K_c K/T_i).
        assert!(worst < 2e-3, "worst deviation {worst}");
    }

    #[test]
    fn pi_without_cancellation_matches_the_second_order_closed_form() {
        // Plant 1/(τs + 1), PI: closed loop K_c(T_i s + 1)/(τ T_i s² + T_i(1 + K_c)s + K_c).
        // Choose τ = 1, K_c = 3, T_i = 0.5: denominator 0.5 s² + 2 s + 3 → s² + 4s + 6,
        // poles −2 ± j√2; numerator 6(0.5 s + 1) = 3s + 6.
        let (tau, kc, ti) = (1.0, 3.0, 0.5);
        let h = 1e-4;
        let mut pid = Pid::new(unlimited(IsaGains { kc, ti, td: 0.0 }, h)).unwrap();
        let mut y = 0.0;
        let w = 2f64.sqrt();
        // Y(s) = (3s + 6)/(s (s² + 4s + 6)) = 1/s − ((s + 2) − 1)/((s + 2)² + 2)
        //      → y(t) = 1 − e^{−2t}(cos √2 t − sin √2 t / √2).
        let exact = |t: f64| 1.0 - (-2.0 * t).exp() * ((w * t).cos() - (w * t).sin() / w);
        let mut worst: f64 = 0.0;
        for i in 1..=30_000 {
            let u = pid.step(1.0, y).u;
            y = lag_step(y, u, tau, 1.0, h);
            worst = worst.max((y - exact(i as f64 * h)).abs());
        }
        assert!(worst < 2e-3, "worst deviation {worst}");
    }

    #[test]
    fn filtered_derivative_of_a_ramp_settles_at_kc_td() {
        // e = t (measurement −t, setpoint 0) → D → K_c T_d · 1.
        let gains = IsaGains {
            kc: 2.0,
            ti: f64::INFINITY,
            td: 0.3,
        };
        let h = 1e-3;
        let mut pid = Pid::new(unlimited(gains, h)).unwrap();
        let mut out = 0.0;
        let n = 5000;
        for i in 0..n {
            let t = i as f64 * h;
            out = pid.step(0.0, -t).u;
        }
        let t_end = (n - 1) as f64 * h;
        let d = out - gains.kc * t_end;
        assert!(
            (d - gains.kc * gains.td).abs() < 1e-9,
            "derivative term {d}"
        );
        // The same with derivative on error.
        let mut s = unlimited(gains, h);
        s.derivative_on_measurement = false;
        let mut pid = Pid::new(s).unwrap();
        for i in 0..n {
            out = pid.step(i as f64 * h, 0.0).u;
        }
        assert!((out - gains.kc * t_end - gains.kc * gains.td).abs() < 1e-9);
    }

    #[test]
    fn anti_windup_shortens_the_recovery_from_saturation() {
        // A lag driven to a setpoint it can only reach with the output near its limit.
        let gains = IsaGains {
            kc: 2.0,
            ti: 0.2,
            td: 0.0,
        };
        let h = 1e-3;
        let overshoot = |aw: AntiWindup| {
            let s = PidSettings {
                gains,
                dt: h,
                output_min: -1.0,
                output_max: 1.0,
                anti_windup: aw,
                ..PidSettings::default()
            };
            let mut pid = Pid::new(s).unwrap();
            let mut y: f64 = 0.0;
            let mut peak: f64 = 0.0;
            for _ in 0..20_000 {
                let u = pid.step(0.8, y).u;
                assert!((-1.0..=1.0).contains(&u));
                y = lag_step(y, u, 1.0, 1.0, h);
                peak = peak.max(y);
            }
            assert!((y - 0.8).abs() < 1e-3, "settles: {y}");
            peak - 0.8
        };
        let none = overshoot(AntiWindup::None);
        let back = overshoot(AntiWindup::BackCalculation {
            tracking_time: None,
        });
        let cond = overshoot(AntiWindup::Conditional);
        assert!(none > 0.05, "wind-up overshoot {none}");
        assert!(back < 0.5 * none, "back-calculation {back} vs none {none}");
        assert!(cond < 0.5 * none, "conditional {cond} vs none {none}");
    }

    #[test]
    fn non_finite_measurements_hold_the_last_output() {
        let mut pid = Pid::new(PidSettings::default()).unwrap();
        let good = pid.step(5.0, 4.0);
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let out = pid.step(5.0, bad);
            assert_eq!(out.status, StepStatus::HeldNonFinite);
            assert_eq!(out.u, good.u);
            let out = pid.step(bad, 4.0);
            assert_eq!(out.u, good.u);
        }
        // Huge finite values saturate but stay finite.
        let out = pid.step(1e308, -1e308);
        assert!(out.u.is_finite());
        let out = pid.step(5.0, 4.0);
        assert!(out.u.is_finite());
    }

    #[test]
    fn settings_are_validated() {
        let mut s = PidSettings::default();
        assert!(s.validate().is_ok());
        s.dt = 0.0;
        assert!(matches!(
            s.validate(),
            Err(AdaptError::InvalidSetting { name: "dt", .. })
        ));
        let s = PidSettings {
            output_min: 20.0,
            ..PidSettings::default()
        };
        assert!(Pid::new(s).is_err());
    }
}
