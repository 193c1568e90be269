//! `softctl.Pso` (paper B's particle swarm, a Python fitness) and
//! `softctl.identify_pam` (paper B's identification of Eq 8, a Rust fitness, the GIL
//! released).
//!
//! The swarm's dimension is compiled exactly (1–8); its particle count runs inside a
//! capacity (`Swarm::with_particles`, the same swarm to the bit).

use crate::{float_values, input_err};
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use softctl_adapt::identify::{
    identify_dual, identify_single, IdentifySettings, ModelFit, MuscleRecord, Recording,
};
use softctl_adapt::pso::{Bounds, PsoSettings, Swarm};
use softctl_cli::identification::SwarmBudget;

const D_MAX: usize = 8;
/// Largest swarm.
const PARTICLES_MAX: usize = 1000;

/// One compiled dimension: a swarm stepped with a fitness over slices.
trait SwarmAny: Send + Sync {
    /// One swarm evaluation; stops at the first fitness error.
    fn step(&mut self, f: &mut dyn FnMut(&[f64]) -> PyResult<f64>) -> PyResult<()>;
    /// Runs to the end on one of `softctl_adapt::pso::test_functions` (no Python).
    fn run_named(&mut self, name: Named);
    fn is_done(&self) -> bool;
    fn best(&self) -> (Vec<f64>, f64, usize);
}

/// The Rust fitness functions `minimize` takes by name.
#[derive(Clone, Copy)]
enum Named {
    Sphere,
    Rosenbrock,
    Rastrigin,
}

impl<const D: usize> SwarmAny for Swarm<PARTICLES_MAX, D> {
    fn step(&mut self, f: &mut dyn FnMut(&[f64]) -> PyResult<f64>) -> PyResult<()> {
        let mut error = None;
        Swarm::step(self, |x: &[f64; D]| {
            if error.is_some() {
                return f64::INFINITY;
            }
            match f(x) {
                Ok(v) => v,
                Err(e) => {
                    error = Some(e);
                    f64::INFINITY
                }
            }
        });
        error.map_or(Ok(()), Err)
    }
    fn run_named(&mut self, name: Named) {
        use softctl_adapt::pso::test_functions::{rastrigin, rosenbrock, sphere};
        let f: fn(&[f64; D]) -> f64 = match name {
            Named::Sphere => sphere::<D>,
            Named::Rosenbrock => rosenbrock::<D>,
            Named::Rastrigin => rastrigin::<D>,
        };
        while !Swarm::is_done(self) {
            Swarm::step(self, f);
        }
    }
    fn is_done(&self) -> bool {
        Swarm::is_done(self)
    }
    fn best(&self) -> (Vec<f64>, f64, usize) {
        let b = Swarm::best(self);
        (b.best.to_vec(), b.fitness, b.evaluations)
    }
}

fn pso_settings(
    variant: &str,
    iterations: i64,
    seed: u64,
    velocity_clamp: Option<f64>,
    initial_velocity: f64,
) -> PyResult<PsoSettings> {
    let base = match variant {
        "paper" => PsoSettings::default(),
        "constriction" => PsoSettings::constriction(),
        v => {
            return Err(input_err(format!(
                "variant must be \"paper\" (W = 0.9, C₁ = C₂ = 2) or \"constriction\", got {v:?}"
            )))
        }
    };
    let iterations = usize::try_from(iterations)
        .ok()
        .filter(|n| (1..=1_000_000).contains(n))
        .ok_or_else(|| input_err(format!("iterations must be in 1–1e6, got {iterations}")))?;
    let s = PsoSettings {
        iterations,
        seed,
        velocity_clamp,
        initial_velocity,
        ..base
    };
    s.validate().map_err(|e| input_err(e.to_string()))?;
    Ok(s)
}

/// Paper B's particle swarm optimiser (Eq 9–10): global best, velocities reflected to
/// zero at the box.
#[pyclass(name = "Pso", module = "softctl._softctl")]
pub struct Pso {
    bounds: (Vec<f64>, Vec<f64>),
    settings: PsoSettings,
    particles: usize,
}

#[pymethods]
impl Pso {
    /// `bounds` is `(D, 2)`: a `[lo, hi]` row per dimension (D in 1–8). Defaults are
    /// paper B's swarm: 50 particles, 20 iterations, `W = 0.9`, `C₁ = C₂ = 2`
    /// (`variant="constriction"` for Clerc–Kennedy's coefficients).
    #[new]
    #[pyo3(signature = (bounds, swarm = 50, iterations = 20, seed = 0, variant = "paper",
                        velocity_clamp = None, initial_velocity = 0.0))]
    fn new(
        bounds: &Bound<'_, PyAny>,
        swarm: i64,
        iterations: i64,
        seed: u64,
        variant: &str,
        velocity_clamp: Option<f64>,
        initial_velocity: f64,
    ) -> PyResult<Self> {
        let (shape, a) = float_values("bounds", bounds)?;
        let d = match shape.as_slice() {
            [d, 2] if (1..=D_MAX).contains(d) => *d,
            s => {
                return Err(input_err(format!(
                    "bounds must have shape (D, 2) with D in 1–{D_MAX}, got {s:?}"
                )))
            }
        };
        let lo: Vec<f64> = (0..d).map(|i| a[2 * i]).collect();
        let hi: Vec<f64> = (0..d).map(|i| a[2 * i + 1]).collect();
        if lo.iter().chain(&hi).any(|v| !v.is_finite()) || lo.iter().zip(&hi).any(|(l, h)| l >= h) {
            return Err(input_err("bounds must be finite with lo < hi in every row"));
        }
        let particles = usize::try_from(swarm)
            .ok()
            .filter(|n| (1..=PARTICLES_MAX).contains(n))
            .ok_or_else(|| input_err(format!("swarm must be in 1–{PARTICLES_MAX}, got {swarm}")))?;
        let settings = pso_settings(variant, iterations, seed, velocity_clamp, initial_velocity)?;
        Ok(Pso {
            bounds: (lo, hi),
            settings,
            particles,
        })
    }

    /// Minimises `f` (an ndarray `(D,)` → float) from a fresh swarm: `(best_x, best_cost)`.
    /// A fitness that raises stops the search with its exception; NaN counts as +∞.
    /// `f` may also name a Rust test function (`"sphere"`, `"rosenbrock"`,
    /// `"rastrigin"`), which runs with the GIL released.
    fn minimize<'py>(
        &self,
        py: Python<'py>,
        f: &Bound<'py, PyAny>,
    ) -> PyResult<(Bound<'py, PyArray1<f64>>, f64)> {
        let named = match f.extract::<String>() {
            Ok(name) => Some(match name.as_str() {
                "sphere" => Named::Sphere,
                "rosenbrock" => Named::Rosenbrock,
                "rastrigin" => Named::Rastrigin,
                other => {
                    return Err(input_err(format!(
                        "f must be callable or one of \"sphere\", \"rosenbrock\", \"rastrigin\", got {other:?}"
                    )))
                }
            }),
            Err(_) if f.is_callable() => None,
            Err(_) => return Err(crate::type_err("f must be callable: ndarray -> float")),
        };
        let (lo, hi) = &self.bounds;
        macro_rules! swarm {
            ($($d:literal)*) => {
                match lo.len() {
                    $($d => Box::new(Swarm::<PARTICLES_MAX, $d>::with_particles(
                        self.settings,
                        Bounds {
                            lo: core::array::from_fn(|i| lo[i]),
                            hi: core::array::from_fn(|i| hi[i]),
                        },
                        self.particles,
                    ).map_err(|e| input_err(e.to_string()))?) as Box<dyn SwarmAny>,)*
                    _ => unreachable!("D checked at construction"),
                }
            };
        }
        let mut swarm = swarm!(1 2 3 4 5 6 7 8);
        if let Some(name) = named {
            let (best, cost, _) = py.detach(|| {
                swarm.run_named(name);
                swarm.best()
            });
            return Ok((PyArray1::from_vec(py, best), cost));
        }
        let mut fitness = |x: &[f64]| -> PyResult<f64> {
            let v = f.call1((PyArray1::from_slice(py, x),))?;
            v.extract::<f64>().map_err(|_| {
                crate::type_err(format!(
                    "f must return a float, got {}",
                    v.get_type()
                        .name()
                        .map(|n| n.to_string())
                        .unwrap_or_default()
                ))
            })
        };
        while !swarm.is_done() {
            swarm.step(&mut fitness)?;
        }
        let (best, cost, _) = swarm.best();
        Ok((PyArray1::from_vec(py, best), cost))
    }

    /// `(particles, iterations)`.
    #[getter]
    fn size(&self) -> (usize, usize) {
        (self.particles, self.settings.iterations)
    }
}

fn fit_dict<'py>(py: Python<'py>, fit: &ModelFit) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("p1", fit.model.p1)?;
    d.set_item("p2", fit.model.p2)?;
    d.set_item("p3", fit.model.p3)?;
    d.set_item("fitness", fit.result.fitness)?;
    d.set_item("evaluations", fit.result.evaluations)?;
    Ok(d)
}

/// Paper B's identification of Eq 8 (`ẍ = −P₁x − P₂ẋ + P₃V`) by PSO on recorded muscle
/// lengths and voltages: `t` (samples,), uniform; `volts` and `lengths` (samples, M).
/// `model="single"`: one parameter set for every muscle (M in 1–4); `"dual"`: muscles
/// 1–2 and 3–4 each their own (M = 4). `budget`: `"converging"` (constriction, 50 × 300,
/// the controllers' default), `"paper"` (paper B's 50 × 20) or `"large"` (100 × 200).
/// Returns `{"p1", "p2", "p3", "fitness", "evaluations"}` (fitness: the sum of the
/// muscles' length RMSEs), or `{"upper": …, "lower": …}` for the dual model. The GIL is
/// released while the swarm runs.
#[pyfunction]
#[pyo3(signature = (t, volts, lengths, model = "single", budget = "converging", seed = 0,
                    bounds = (0.0, 2.0)))]
#[allow(clippy::too_many_arguments)]
pub fn identify_pam<'py>(
    py: Python<'py>,
    t: &Bound<'py, PyAny>,
    volts: &Bound<'py, PyAny>,
    lengths: &Bound<'py, PyAny>,
    model: &str,
    budget: &str,
    seed: u64,
    bounds: (f64, f64),
) -> PyResult<Bound<'py, PyDict>> {
    let budget = match budget {
        "converging" => SwarmBudget::Converging,
        "paper" => SwarmBudget::Paper,
        "large" => SwarmBudget::Large,
        b => {
            return Err(input_err(format!(
                "budget must be \"converging\", \"paper\" or \"large\", got {b:?}"
            )))
        }
    };
    let dual = match model {
        "single" => false,
        "dual" => true,
        m => {
            return Err(input_err(format!(
                "model must be \"single\" or \"dual\", got {m:?}"
            )))
        }
    };
    let (t_shape, tv) = float_values("t", t)?;
    if t_shape.len() != 1 || tv.len() < 3 {
        return Err(input_err(
            "t must have shape (samples,) with at least 3 samples",
        ));
    }
    let dt = (tv[tv.len() - 1] - tv[0]) / (tv.len() - 1) as f64;
    let uniform = dt.is_finite()
        && dt > 0.0
        && tv
            .windows(2)
            .all(|w| ((w[1] - w[0]) - dt).abs() <= 1e-6 * dt);
    if !uniform {
        return Err(input_err(
            "t must be finite, increasing and uniformly spaced",
        ));
    }
    let columns = |name: &str, a: &Bound<'py, PyAny>| -> PyResult<Vec<Vec<f64>>> {
        let (shape, flat) = float_values(name, a)?;
        let (n, m) = match shape.as_slice() {
            [n, m] => (*n, *m),
            [n] => (*n, 1),
            s => {
                return Err(input_err(format!(
                    "{name} must have shape ({}, M), got {s:?}",
                    tv.len()
                )))
            }
        };
        if n != tv.len() || m == 0 || m > 4 {
            return Err(input_err(format!(
                "{name} must have shape ({}, M) with M in 1–4, got {shape:?}",
                tv.len(),
            )));
        }
        if flat.iter().any(|x| !x.is_finite()) {
            return Err(input_err(format!("{name} must be finite")));
        }
        Ok((0..m)
            .map(|c| (0..n).map(|r| flat[r * m + c]).collect())
            .collect())
    };
    let volts = columns("volts", volts)?;
    let lengths = columns("lengths", lengths)?;
    if volts.len() != lengths.len() {
        return Err(input_err(format!(
            "volts and lengths must have the same muscles, got {} and {}",
            volts.len(),
            lengths.len()
        )));
    }
    if dual && volts.len() != 4 {
        return Err(input_err(
            "model=\"dual\" needs four muscles (volts and lengths (samples, 4))",
        ));
    }
    let (particles, _) = budget.size();
    let settings = IdentifySettings {
        pso: PsoSettings {
            seed,
            ..budget.pso()
        },
        bounds: Bounds::uniform(bounds.0, bounds.1),
    };
    settings
        .validate()
        .map_err(|e| input_err(format!("bounds: {e}")))?;
    let m = volts.len();
    let fit = py.detach(|| {
        let rec = |i: usize| MuscleRecord::new(&lengths[i], &volts[i]);
        let err = |e: softctl_adapt::AdaptError| e.to_string();
        macro_rules! single {
            ($n:literal) => {
                match m {
                    1 => identify_single::<$n, 1>(
                        &Recording {
                            dt,
                            muscles: [rec(0)],
                        },
                        &settings,
                    ),
                    2 => identify_single::<$n, 2>(
                        &Recording {
                            dt,
                            muscles: [rec(0), rec(1)],
                        },
                        &settings,
                    ),
                    3 => identify_single::<$n, 3>(
                        &Recording {
                            dt,
                            muscles: [rec(0), rec(1), rec(2)],
                        },
                        &settings,
                    ),
                    _ => identify_single::<$n, 4>(
                        &Recording {
                            dt,
                            muscles: [rec(0), rec(1), rec(2), rec(3)],
                        },
                        &settings,
                    ),
                }
                .map(|f| (f, None))
            };
        }
        macro_rules! dual {
            ($n:literal) => {
                identify_dual::<$n>(
                    &Recording {
                        dt,
                        muscles: [rec(0), rec(1)],
                    },
                    &Recording {
                        dt,
                        muscles: [rec(2), rec(3)],
                    },
                    &settings,
                )
                .map(|d| (d.upper, Some(d.lower)))
            };
        }
        match (dual, particles) {
            (false, 100) => single!(100),
            (false, _) => single!(50),
            (true, 100) => dual!(100),
            (true, _) => dual!(50),
        }
        .map_err(err)
    });
    let (first, lower) = fit.map_err(input_err)?;
    match lower {
        None => fit_dict(py, &first),
        Some(lower) => {
            let d = PyDict::new(py);
            d.set_item("upper", fit_dict(py, &first)?)?;
            d.set_item("lower", fit_dict(py, &lower)?)?;
            Ok(d)
        }
    }
}
