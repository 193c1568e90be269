//! `softctl.Mrac`, `softctl.Rls` and `softctl.Ilc`: the adaptive laws of
//! `crates/adapt`, stepped from Python.
//!
//! Their Rust types carry their sizes as const parameters. MRAC's joints and
//! parameters are independent except for `Ω = Σ θ Φ`, so a problem is padded exactly
//! into the compiled `Mrac<8, 4>` (extra entries have Γ = σ = 0, Φ = 0, θ = 0 and add
//! exact zeros after the real terms). RLS couples every parameter through its
//! covariance (and its trace bound), so each size 1–8 is compiled on its own. The ILC's
//! buffers are slices already.

use crate::{float_values as floats, input_err};
use nalgebra::{SMatrix, SVector};
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;
use softctl_adapt::ilc::{Ilc as IlcLaw, IlcSettings, QFilter};
use softctl_adapt::mrac::{Mrac as MracLaw, MracSettings, OmegaPath, ThetaBounds};
use softctl_adapt::rls::{CovarianceGuard, Rls as RlsLaw, RlsSettings};
use softctl_adapt::StepStatus;

fn status_text(s: StepStatus) -> &'static str {
    match s {
        StepStatus::Ok => "ok",
        StepStatus::Saturated => "saturated",
        _ => "held",
    }
}

/// A `(rows, cols)` argument, or a scalar for every entry; finite.
fn grid(name: &str, obj: &Bound<'_, PyAny>, rows: usize, cols: usize) -> PyResult<Vec<f64>> {
    let (shape, v) = floats(name, obj)?;
    let v = match shape.as_slice() {
        [] => vec![v[0]; rows * cols],
        [r, c] if *r == rows && *c == cols => v,
        [k] if *k == rows * cols && (rows == 1 || cols == 1) => v,
        _ => {
            return Err(input_err(format!(
                "{name} must be a scalar or have shape ({rows}, {cols}), got {shape:?}"
            )))
        }
    };
    if v.iter().any(|x| !x.is_finite()) {
        return Err(input_err(format!("{name} must be finite")));
    }
    Ok(v)
}

// ---------------------------------------------------------------------------- MRAC

const J_MAX: usize = 8;
const L_MAX: usize = 4;

/// Paper A's MRAC (Eq 8–11) for `L` joints with `J` parameters each: the reference
/// model, the σ-modified adaptive law with its dead band, and `Ω = Σ θ Φ`.
#[pyclass(name = "Mrac", module = "softctl._softctl")]
pub struct Mrac {
    law: MracLaw<J_MAX, L_MAX>,
    j: usize,
    l: usize,
}

impl Mrac {
    fn pad_matrix(&self, v: &[f64]) -> SMatrix<f64, J_MAX, L_MAX> {
        let (j, l) = (self.j, self.l);
        SMatrix::from_fn(|r, c| if r < j && c < l { v[r * l + c] } else { 0.0 })
    }
}

#[pymethods]
impl Mrac {
    /// `gamma` (J, L) sets the sizes: J parameters per joint, L joints (a 1-D `gamma`
    /// is one joint). `sigma` and the bounds are (J, L) or a scalar; `alpha` (L,) or a
    /// scalar.
    #[new]
    #[pyo3(signature = (gamma, sigma = None, alpha = None, dt = 1.0 / 300.0,
                        deadband = softctl_adapt::mrac::PAPER_DEADBAND, follow_goal = false,
                        theta0 = None, theta_min = None, theta_max = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        gamma: &Bound<'_, PyAny>,
        sigma: Option<&Bound<'_, PyAny>>,
        alpha: Option<&Bound<'_, PyAny>>,
        dt: f64,
        deadband: f64,
        follow_goal: bool,
        theta0: Option<&Bound<'_, PyAny>>,
        theta_min: Option<&Bound<'_, PyAny>>,
        theta_max: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let (shape, _) = floats("gamma", gamma)?;
        let (j, l) = match shape.as_slice() {
            [j] => (*j, 1),
            [j, l] => (*j, *l),
            s => {
                return Err(input_err(format!(
                    "gamma must have shape (J, L), got {s:?}"
                )))
            }
        };
        if j == 0 || j > J_MAX || l == 0 || l > L_MAX {
            return Err(input_err(format!(
                "gamma's shape ({j}, {l}) must be within (1–{J_MAX}, 1–{L_MAX})"
            )));
        }
        let mut m = Mrac {
            law: MracLaw::new(MracSettings::default()).map_err(|e| input_err(e.to_string()))?,
            j,
            l,
        };
        let g = grid("gamma", gamma, j, l)?;
        let sg = match sigma {
            None => vec![0.1; j * l],
            Some(s) => grid("sigma", s, j, l)?,
        };
        let al = match alpha {
            None => vec![1.0; l],
            Some(a) => grid("alpha", a, 1, l)?,
        };
        let bounds = match (theta_min, theta_max) {
            (None, None) => None,
            (lo, hi) => {
                let lo = lo.map(|b| grid("theta_min", b, j, l)).transpose()?;
                let hi = hi.map(|b| grid("theta_max", b, j, l)).transpose()?;
                let lo = lo.unwrap_or(vec![f64::NEG_INFINITY; j * l]);
                let hi = hi.unwrap_or(vec![f64::INFINITY; j * l]);
                Some(ThetaBounds {
                    min: m.pad_matrix(&lo),
                    max: m.pad_matrix(&hi),
                })
            }
        };
        let settings = MracSettings {
            dt,
            alpha: SVector::from_fn(|c, _| if c < l { al[c] } else { 0.0 }),
            follow_goal,
            gamma: m.pad_matrix(&g),
            sigma: m.pad_matrix(&sg),
            deadband,
            bounds,
            path: OmegaPath::PredictionModel,
        };
        let theta = match theta0 {
            None => SMatrix::zeros(),
            Some(t) => m.pad_matrix(&grid("theta0", t, j, l)?),
        };
        m.law = MracLaw::with_theta(settings, theta).map_err(|e| input_err(e.to_string()))?;
        Ok(m)
    }

    /// One tick: goal (L,), measured joint angles (L,) and regressor Φ (J, L) in;
    /// `(omega (L,), status)` out, status `"ok"`, `"saturated"` (a θ bound hit) or
    /// `"held"` (a NaN or infinite input: nothing changed, Ω is the last good one).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        q_goal: &Bound<'py, PyAny>,
        q: &Bound<'py, PyAny>,
        phi: &Bound<'py, PyAny>,
    ) -> PyResult<(Bound<'py, PyArray1<f64>>, &'static str)> {
        let (j, l) = (self.j, self.l);
        let vec_arg = |name: &str, o: &Bound<'py, PyAny>| -> PyResult<SVector<f64, L_MAX>> {
            let (shape, v) = floats(name, o)?;
            if !(shape == [l] || (shape.is_empty() && l == 1)) {
                return Err(input_err(format!(
                    "{name} must have shape ({l},), got {shape:?}"
                )));
            }
            Ok(SVector::from_fn(|c, _| if c < l { v[c] } else { 0.0 }))
        };
        let goal = vec_arg("q_goal", q_goal)?;
        let q = vec_arg("q", q)?;
        let (shape, pv) = floats("phi", phi)?;
        if !(shape == [j, l] || (l == 1 && shape == [j])) {
            return Err(input_err(format!(
                "phi must have shape ({j}, {l}), got {shape:?}"
            )));
        }
        let phi = self.pad_matrix(&pv);
        let out = self.law.step(&goal, &q, &phi);
        Ok((
            PyArray1::from_slice(py, &out.omega.as_slice()[..l]),
            status_text(out.status),
        ))
    }

    /// The parameters θ, (J, L).
    #[getter]
    fn theta<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let t = self.law.theta();
        let rows: Vec<Vec<f64>> = (0..self.j)
            .map(|r| (0..self.l).map(|c| t[(r, c)]).collect())
            .collect();
        PyArray2::from_vec2(py, &rows).expect("rectangular")
    }

    /// The reference `q_ref` used by the last step, (L,).
    #[getter]
    fn q_ref<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.law.last().q_ref.as_slice()[..self.l])
    }

    /// Restart the reference model at the next measurement (θ is kept).
    fn reset(&mut self) {
        self.law.reset();
    }

    /// `(J, L)`.
    #[getter]
    fn shape(&self) -> (usize, usize) {
        (self.j, self.l)
    }
}

// ----------------------------------------------------------------------------- RLS

/// One compiled RLS size.
trait RlsAny: Send + Sync {
    fn update(&mut self, phi: &[f64], y: f64) -> (f64, StepStatus);
    fn estimate(&self) -> Vec<f64>;
    fn covariance(&self) -> Vec<f64>;
    fn reset_covariance(&mut self);
}

impl<const P: usize> RlsAny for RlsLaw<P> {
    fn update(&mut self, phi: &[f64], y: f64) -> (f64, StepStatus) {
        let out = RlsLaw::update(self, &SVector::from_column_slice(phi), y);
        (out.error, out.status)
    }
    fn estimate(&self) -> Vec<f64> {
        RlsLaw::estimate(self).as_slice().to_vec()
    }
    fn covariance(&self) -> Vec<f64> {
        RlsLaw::covariance(self).transpose().as_slice().to_vec()
    }
    fn reset_covariance(&mut self) {
        RlsLaw::reset_covariance(self)
    }
}

const P_MAX: usize = 8;

/// Recursive least squares with exponential forgetting and a covariance trace guard
/// (paper A's baseline estimator): `y ≈ φᵀθ`.
#[pyclass(name = "Rls", module = "softctl._softctl")]
pub struct Rls {
    law: Box<dyn RlsAny>,
    p: usize,
}

#[pymethods]
impl Rls {
    /// `theta0` (P,) sets the size (1–8).
    #[new]
    #[pyo3(signature = (theta0, forgetting = 0.99, initial_covariance = 1e3,
                        trace_max = 1e6, guard = "clamp"))]
    fn new(
        theta0: &Bound<'_, PyAny>,
        forgetting: f64,
        initial_covariance: f64,
        trace_max: f64,
        guard: &str,
    ) -> PyResult<Self> {
        let (shape, t0) = floats("theta0", theta0)?;
        let p = match shape.as_slice() {
            [] => 1,
            [p] if (1..=P_MAX).contains(p) => *p,
            s => {
                return Err(input_err(format!(
                    "theta0 must have shape (P,) with P in 1–{P_MAX}, got {s:?}"
                )))
            }
        };
        if t0.iter().any(|v| !v.is_finite()) {
            return Err(input_err("theta0 must be finite"));
        }
        let guard = match guard {
            "clamp" => CovarianceGuard::Clamp,
            "reset" => CovarianceGuard::Reset,
            g => {
                return Err(input_err(format!(
                    "guard must be \"clamp\" or \"reset\", got {g:?}"
                )))
            }
        };
        let settings = RlsSettings {
            forgetting,
            initial_covariance,
            trace_max,
            guard,
        };
        macro_rules! sized {
            ($($n:literal)*) => {
                match p {
                    $($n => Box::new(
                        RlsLaw::<$n>::new(settings, SVector::from_column_slice(&t0))
                            .map_err(|e| input_err(e.to_string()))?,
                    ) as Box<dyn RlsAny>,)*
                    _ => unreachable!("P checked above"),
                }
            };
        }
        let law = sized!(1 2 3 4 5 6 7 8);
        Ok(Rls { law, p })
    }

    /// One sample: regressor φ (P,) and measurement y. Returns `(prediction error
    /// y − φᵀθ before the update, status)`; `"held"` for a NaN or infinite sample.
    fn update(&mut self, phi: &Bound<'_, PyAny>, y: f64) -> PyResult<(f64, &'static str)> {
        let (shape, v) = floats("phi", phi)?;
        if !(shape == [self.p] || (shape.is_empty() && self.p == 1)) {
            return Err(input_err(format!(
                "phi must have shape ({},), got {shape:?}",
                self.p
            )));
        }
        let (e, s) = self.law.update(&v, y);
        Ok((e, status_text(s)))
    }

    /// The estimate θ, (P,).
    #[getter]
    fn estimate<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.law.estimate())
    }

    /// The covariance P, (P, P).
    #[getter]
    fn covariance<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let c = self.law.covariance();
        let rows: Vec<Vec<f64>> = c.chunks(self.p).map(|r| r.to_vec()).collect();
        PyArray2::from_vec2(py, &rows).expect("square")
    }

    /// Back to `P = initial_covariance · I` (the estimate is kept).
    fn reset_covariance(&mut self) {
        self.law.reset_covariance();
    }
}

// ----------------------------------------------------------------------------- ILC

/// Paper B's P-type iterative learning control: `u_{j+1}(t) = Q[u_j(t) + p e_j(t + λ)]`
/// over one wavelength of `length` samples.
#[pyclass(name = "Ilc", module = "softctl._softctl")]
pub struct Ilc {
    law: IlcLaw<Vec<f64>>,
}

#[pymethods]
impl Ilc {
    #[new]
    #[pyo3(signature = (length, gain = 20.0, lead = false, q_filter_pole = None,
                        output_min = 0.0, output_max = 10.0, u0 = 0.0))]
    fn new(
        length: i64,
        gain: f64,
        lead: bool,
        q_filter_pole: Option<f64>,
        output_min: f64,
        output_max: f64,
        u0: f64,
    ) -> PyResult<Self> {
        let n = usize::try_from(length)
            .ok()
            .filter(|n| (1..=100_000_000).contains(n))
            .ok_or_else(|| {
                input_err(format!("length must be an integer in 1–1e8, got {length}"))
            })?;
        if !u0.is_finite() {
            return Err(input_err(format!("u0 must be finite, got {u0}")));
        }
        let settings = IlcSettings {
            gain,
            lead,
            q_filter: match q_filter_pole {
                None => QFilter::None,
                Some(pole) => QFilter::ZeroPhaseFirstOrder { pole },
            },
            output_min,
            output_max,
        };
        let law = IlcLaw::with_buffers(vec![u0; n], vec![0.0; n], settings)
            .map_err(|e| input_err(e.to_string()))?;
        Ok(Ilc { law })
    }

    /// One sample: `(u, status)` for this sample; after the wavelength's last sample
    /// the next iteration's input has been learnt. Status `"ok"`, `"saturated"` or
    /// `"held"` (a NaN or infinite input: the last good error is recorded).
    fn step(&mut self, setpoint: f64, measurement: f64) -> (f64, &'static str) {
        let out = self.law.step(setpoint, measurement);
        (out.u, status_text(out.status))
    }

    /// Back to iteration 0 with every input sample at `u0`.
    #[pyo3(signature = (u0 = 0.0))]
    fn restart(&mut self, u0: f64) -> PyResult<()> {
        if !u0.is_finite() {
            return Err(input_err(format!("u0 must be finite, got {u0}")));
        }
        self.law.restart(u0);
        Ok(())
    }

    /// The input of the current iteration, (length,).
    #[getter]
    fn input<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.law.input())
    }

    /// Iterations completed.
    #[getter]
    fn iteration(&self) -> usize {
        self.law.iteration()
    }

    /// RMS error of the last completed iteration (None before the first).
    #[getter]
    fn last_iteration_rms(&self) -> Option<f64> {
        self.law.last_iteration_rms()
    }

    fn __len__(&self) -> usize {
        self.law.len()
    }
}
