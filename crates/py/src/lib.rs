//! The `softctl` Python module (`softctl._softctl`): pyo3 wrappers over the plant
//! models and the closed-loop runner. No logic of its own beyond argument checking
//! and numpy conversion; every error reaches Python as a `ValueError` or `TypeError`
//! naming the argument, never as a panic.

use nalgebra::{SMatrix, SVector};
use numpy::ndarray::Array2;
use numpy::{AllowTypeChange, IntoPyArray, PyArray1, PyArray2, PyArrayLike1, PyArrayLike2};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use softctl_plant::carr::CarrGeometry;
use softctl_plant::grub::{Grub as GrubModel, GrubParams};
use softctl_plant::king_louie::KingLouie as KingLouieModel;
use softctl_plant::units::rad_to_deg;
use softctl_plant::{simulate_hold, ContinuousAffine, Plant};

/// Any Python object an argument arrives as; converted and checked by [`vector`] and
/// [`matrix`] so that every error names the argument.
type Vec1<'py> = Bound<'py, PyAny>;
type Mat2<'py> = Bound<'py, PyAny>;

/// `obj` as a float array, or a `TypeError` naming the argument.
fn float_array<'a, 'py, T>(name: &str, obj: &'a Bound<'py, PyAny>) -> PyResult<T>
where
    T: FromPyObject<'a, 'py>,
    T::Error: Into<PyErr>,
{
    obj.extract::<T>().map_err(|e| {
        let e: PyErr = e.into();
        PyTypeError::new_err(format!(
            "{name} must be an array of floats: {}",
            e.value(obj.py())
        ))
    })
}

/// A length-`N` vector argument, checked for shape and finiteness.
fn vector<const N: usize>(name: &str, a: &Vec1<'_>) -> PyResult<SVector<f64, N>> {
    let a: PyArrayLike1<'_, f64, AllowTypeChange> = float_array(name, a)?;
    let v = a.as_array();
    if v.len() != N {
        return Err(PyValueError::new_err(format!(
            "{name} must have shape ({N},), got ({},)",
            v.len()
        )));
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "{name} must be finite, got {v}"
        )));
    }
    Ok(SVector::from_iterator(v.iter().copied()))
}

/// An `R × C` matrix argument, checked for shape and finiteness.
fn matrix<const R: usize, const C: usize>(
    name: &str,
    a: &Mat2<'_>,
) -> PyResult<SMatrix<f64, R, C>> {
    let a: PyArrayLike2<'_, f64, AllowTypeChange> = float_array(name, a)?;
    let m = a.as_array();
    if m.shape() != [R, C] {
        return Err(PyValueError::new_err(format!(
            "{name} must have shape ({R}, {C}), got {:?}",
            m.shape()
        )));
    }
    if m.iter().any(|x| !x.is_finite()) {
        return Err(PyValueError::new_err(format!("{name} must be finite")));
    }
    Ok(SMatrix::from_fn(|i, j| m[[i, j]]))
}

/// A finite scalar argument, optionally required positive.
fn scalar(name: &str, v: f64, positive: bool) -> PyResult<f64> {
    if !v.is_finite() || (positive && v <= 0.0) {
        let what = if positive { "finite and > 0" } else { "finite" };
        return Err(PyValueError::new_err(format!(
            "{name} must be {what}, got {v}"
        )));
    }
    Ok(v)
}

fn to_py1<'py, const N: usize>(py: Python<'py>, v: &SVector<f64, N>) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, v.as_slice())
}

fn to_py2<'py, const R: usize, const C: usize>(
    py: Python<'py>,
    m: &SMatrix<f64, R, C>,
) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((R, C), |(i, j)| m[(i, j)]).into_pyarray(py)
}

type Affine<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<f64>>,
);

fn affine_to_py<'py, const NX: usize, const NU: usize>(
    py: Python<'py>,
    m: &ContinuousAffine<NX, NU>,
) -> Affine<'py> {
    (to_py2(py, &m.a), to_py2(py, &m.b), to_py1(py, &m.d))
}

/// The Grub: paper A's 1-DoF inflatable inverted pendulum. State `[q̇, q, p⁺, p⁻]`
/// (rad/s, rad, Pa), input `[p⁺_des, p⁻_des]` (Pa).
#[pyclass(module = "softctl._softctl")]
struct Grub {
    model: GrubModel,
}

#[pymethods]
impl Grub {
    #[new]
    #[pyo3(signature = (payload_kg = softctl_plant::grub::PAPER_PAYLOAD_KG))]
    fn new(payload_kg: f64) -> PyResult<Self> {
        let payload = scalar("payload_kg", payload_kg, false)?;
        if payload < 0.0 {
            return Err(PyValueError::new_err(format!(
                "payload_kg must be ≥ 0, got {payload}"
            )));
        }
        Ok(Grub {
            model: GrubModel::new(GrubParams {
                payload,
                ..GrubParams::default()
            }),
        })
    }

    /// Tip payload, kg.
    #[getter]
    fn payload_kg(&self) -> f64 {
        self.model.params.payload
    }

    /// Rotational inertia about the joint with the payload, kg·m².
    #[getter]
    fn inertia(&self) -> f64 {
        self.model.inertia()
    }

    /// ẋ = f(x, u).
    fn derivative<'py>(
        &self,
        py: Python<'py>,
        x: Vec1<'py>,
        u: Vec1<'py>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (x, u) = (vector::<4>("x", &x)?, vector::<2>("u", &u)?);
        Ok(to_py1(py, &self.model.derivative(0.0, &x, &u)))
    }

    /// Paper A's Eq 1 form at `x`: `(A, B, d)` with `ẋ = A x + B u + d`.
    fn paper_form<'py>(&self, py: Python<'py>, x: Vec1<'py>) -> PyResult<Affine<'py>> {
        let x = vector::<4>("x", &x)?;
        Ok(affine_to_py(py, &self.model.paper_form(&x)))
    }

    /// The state after `duration` s with `u` held, by `steps` RK4 steps.
    #[pyo3(signature = (x0, u, duration, steps = 1000))]
    fn simulate<'py>(
        &self,
        py: Python<'py>,
        x0: Vec1<'py>,
        u: Vec1<'py>,
        duration: f64,
        steps: usize,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (x0, u) = (vector::<4>("x0", &x0)?, vector::<2>("u", &u)?);
        let duration = scalar("duration", duration, true)?;
        if steps == 0 {
            return Err(PyValueError::new_err("steps must be ≥ 1"));
        }
        let model = self.model;
        let x = py.detach(|| simulate_hold(&model, 0.0, &x0, &u, duration, steps));
        Ok(to_py1(py, &x))
    }
}

/// King Louie: paper A's 4-DoF inflatable arm. State `[q̇₁…₄, q₁…₄, p⁺₁…₄, p⁻₁…₄]`,
/// input `[p⁺_des,1…4, p⁻_des,1…4]` (Pa).
#[pyclass(module = "softctl._softctl")]
struct KingLouie {
    model: KingLouieModel,
}

#[pymethods]
impl KingLouie {
    #[new]
    #[pyo3(signature = (payload_kg = 0.0))]
    fn new(payload_kg: f64) -> PyResult<Self> {
        let mut k = KingLouie {
            model: KingLouieModel::default(),
        };
        k.set_payload_kg(payload_kg)?;
        Ok(k)
    }

    /// End-effector payload, kg (attach or remove at any time).
    #[getter]
    fn payload_kg(&self) -> f64 {
        self.model.payload()
    }

    #[setter]
    fn set_payload_kg(&mut self, payload_kg: f64) -> PyResult<()> {
        let m = scalar("payload_kg", payload_kg, false)?;
        if m < 0.0 {
            return Err(PyValueError::new_err(format!(
                "payload_kg must be ≥ 0, got {m}"
            )));
        }
        self.model.set_payload(m);
        Ok(())
    }

    /// Joint-space mass matrix M(q), kg·m².
    fn mass_matrix<'py>(
        &self,
        py: Python<'py>,
        q: Vec1<'py>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let q = vector::<4>("q", &q)?;
        Ok(to_py2(py, &self.model.chain().mass_matrix(&q)))
    }

    /// Gravity torques g(q) = ∂V/∂q, N·m.
    fn gravity<'py>(&self, py: Python<'py>, q: Vec1<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let q = vector::<4>("q", &q)?;
        Ok(to_py1(py, &self.model.chain().gravity(&q)))
    }

    /// End-effector position in the base frame, m.
    fn end_effector<'py>(
        &self,
        py: Python<'py>,
        q: Vec1<'py>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let q = vector::<4>("q", &q)?;
        Ok(to_py1(py, &self.model.end_effector_position(&q)))
    }

    /// ẋ = f(x, u).
    fn derivative<'py>(
        &self,
        py: Python<'py>,
        x: Vec1<'py>,
        u: Vec1<'py>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (x, u) = (vector::<16>("x", &x)?, vector::<8>("u", &u)?);
        Ok(to_py1(py, &self.model.derivative(0.0, &x, &u)))
    }

    /// Paper A's Eq 1 form at `x`: `(A, B, d)` with `ẋ = A(x) x + B u + d`.
    fn paper_form<'py>(&self, py: Python<'py>, x: Vec1<'py>) -> PyResult<Affine<'py>> {
        let x = vector::<16>("x", &x)?;
        Ok(affine_to_py(py, &self.model.paper_form(&x)))
    }

    /// The arm as URDF text.
    fn urdf(&self) -> PyResult<String> {
        let mut s = String::new();
        self.model
            .write_urdf(&mut s)
            .map_err(|e| PyValueError::new_err(format!("URDF export failed: {e}")))?;
        Ok(s)
    }
}

/// CARR inverse kinematics: the four muscle lengths (m) at `theta = [θ_x, θ_y]` (rad).
#[pyfunction]
fn carr_lengths<'py>(py: Python<'py>, theta: Vec1<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let t = vector::<2>("theta", &theta)?;
    Ok(PyArray1::from_slice(
        py,
        &CarrGeometry::default().lengths(&t),
    ))
}

/// CARR forward kinematics: `[θ_x, θ_y]` (rad) from four muscle lengths (m).
#[pyfunction]
fn carr_angles<'py>(py: Python<'py>, lengths: Vec1<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let l = vector::<4>("lengths", &lengths)?;
    let t = CarrGeometry::default()
        .angles(&[l[0], l[1], l[2], l[3]])
        .map_err(|e| PyValueError::new_err(format!("lengths: {e}")))?;
    Ok(to_py1(py, &t))
}

/// Exact zero-order hold of `ẋ = A x + B u + d` over `dt`: `(A_d, B_d, d_d)`.
/// Sizes up to 16 states and 8 inputs.
#[pyfunction]
fn zoh<'py>(
    py: Python<'py>,
    a: Mat2<'py>,
    b: Mat2<'py>,
    d: Vec1<'py>,
    dt: f64,
) -> PyResult<Affine<'py>> {
    let dt = scalar("dt", dt, true)?;
    let shape = |name: &str, m: &Mat2<'py>| -> PyResult<Vec<usize>> {
        let m: PyArrayLike2<'_, f64, AllowTypeChange> = float_array(name, m)?;
        Ok(m.as_array().shape().to_vec())
    };
    let (nx, nu) = (shape("a", &a)?[0], shape("b", &b)?[1]);
    macro_rules! sized {
        ($nx:literal, $nu:literal) => {{
            let m = ContinuousAffine::<$nx, $nu> {
                a: matrix::<$nx, $nx>("a", &a)?,
                b: matrix::<$nx, $nu>("b", &b)?,
                d: vector::<$nx>("d", &d)?,
            };
            let z = softctl_plant::zoh(&m, dt);
            return Ok((to_py2(py, &z.a), to_py2(py, &z.b), to_py1(py, &z.d)));
        }};
    }
    match (nx, nu) {
        (1, 1) => sized!(1, 1),
        (2, 1) => sized!(2, 1),
        (2, 2) => sized!(2, 2),
        (4, 1) => sized!(4, 1),
        (4, 2) => sized!(4, 2),
        (8, 4) => sized!(8, 4),
        (16, 8) => sized!(16, 8),
        _ => Err(PyValueError::new_err(format!(
            "a, b: supported (states, inputs) are (1,1) (2,1) (2,2) (4,1) (4,2) (8,4) (16,8), got ({nx},{nu})"
        ))),
    }
}

/// A Grub run as a dict of numpy arrays and metrics.
fn grub_run_to_py<'py>(
    py: Python<'py>,
    r: &softctl_cli::grub::GrubRun,
    mcap_path: Option<std::path::PathBuf>,
) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
    if let Some(path) = mcap_path {
        r.write_mcap(&path)
            .map_err(|e| pyo3::exceptions::PyOSError::new_err(format!("mcap_path: {e}")))?;
    }
    let d = pyo3::types::PyDict::new(py);
    d.set_item("controller", r.controller)?;
    d.set_item("t", PyArray1::from_slice(py, &r.t))?;
    d.set_item("q_goal", PyArray1::from_slice(py, &r.q_goal))?;
    d.set_item("q", PyArray1::from_slice(py, &r.q))?;
    d.set_item("q_ref", PyArray1::from_slice(py, &r.q_ref))?;
    d.set_item("omega", PyArray1::from_slice(py, &r.omega))?;
    d.set_item(
        "inertia_estimate",
        PyArray1::from_slice(py, &r.inertia_estimate),
    )?;
    let x = Array2::from_shape_fn((r.x.len(), 4), |(k, j)| r.x[k][j]);
    d.set_item("x", x.into_pyarray(py))?;
    let u = Array2::from_shape_fn((r.u.len(), 2), |(k, j)| r.u[k][j]);
    d.set_item("u", u.into_pyarray(py))?;
    d.set_item("rms_deg", rad_to_deg(r.metrics.rms))?;
    d.set_item("goal_error_deg", rad_to_deg(r.metrics.goal_error))?;
    d.set_item("rise_time_s", r.metrics.rise_time)?;
    d.set_item("solver_failures", r.solver_failures)?;
    Ok(d)
}

/// The built-in default closed-loop run (the Grub with 3 lb under nominal MPC); see
/// [`run_grub`] for what it returns.
#[pyfunction]
#[pyo3(signature = (seed = 1, mcap_path = None))]
fn run_default<'py>(
    py: Python<'py>,
    seed: u64,
    mcap_path: Option<std::path::PathBuf>,
) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
    let setup = softctl_cli::grub::GrubSetup {
        seed,
        ..Default::default()
    };
    let r = py
        .detach(|| softctl_cli::grub::run_grub(&setup))
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    grub_run_to_py(py, &r, mcap_path)
}

/// One closed-loop Grub run (paper A) with `controller` one of `"pid"`, `"mpc"`,
/// `"mrac-mpc"` (Ω in the prediction model, Eq 7) or `"mrac-input"` (Eq 12). Returns a
/// dict of numpy arrays `t`, `q_goal`, `q`, `q_ref` (rad), `x` (n × 4), `u` (n × 2, Pa),
/// `omega`, `inertia_estimate` (NaN unless `rls_initial_inertia` is given), and the
/// metrics `rms_deg`, `goal_error_deg`, `rise_time_s`, `solver_failures`.
#[pyfunction]
#[pyo3(signature = (
    controller = "mpc",
    payload_kg = softctl_plant::grub::PAPER_PAYLOAD_KG,
    model_inertia = 0.1,
    goals_deg = None,
    hold_s = 10.0,
    seed = 1,
    rls_initial_inertia = None,
    mcap_path = None,
))]
fn run_grub<'py>(
    py: Python<'py>,
    controller: &str,
    payload_kg: f64,
    model_inertia: f64,
    goals_deg: Option<Vec<f64>>,
    hold_s: f64,
    seed: u64,
    rls_initial_inertia: Option<f64>,
    mcap_path: Option<std::path::PathBuf>,
) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
    use softctl_adapt::mrac::OmegaPath;
    use softctl_cli::grub::{GrubControl, GrubSetup};
    let control = match controller {
        "pid" => GrubControl::Pid,
        "mpc" => GrubControl::Mpc,
        "mrac-mpc" => GrubControl::MracMpc(OmegaPath::PredictionModel),
        "mrac-input" => GrubControl::MracMpc(OmegaPath::Input),
        other => {
            return Err(PyValueError::new_err(format!(
                "controller must be one of \"pid\", \"mpc\", \"mrac-mpc\", \"mrac-input\", got {other:?}"
            )))
        }
    };
    let base = GrubSetup::for_control(control);
    let setup = GrubSetup {
        payload_kg,
        model_inertia,
        goals_deg: goals_deg.unwrap_or(base.goals_deg.clone()),
        hold: hold_s,
        seed,
        rls_initial_inertia,
        ..base
    };
    let r = py
        .detach(|| softctl_cli::grub::run_grub(&setup))
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    grub_run_to_py(py, &r, mcap_path)
}

/// The compiled core of the `softctl` package.
#[pymodule]
fn _softctl(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Grub>()?;
    m.add_class::<KingLouie>()?;
    m.add_function(wrap_pyfunction!(carr_lengths, m)?)?;
    m.add_function(wrap_pyfunction!(carr_angles, m)?)?;
    m.add_function(wrap_pyfunction!(zoh, m)?)?;
    m.add_function(wrap_pyfunction!(run_default, m)?)?;
    m.add_function(wrap_pyfunction!(run_grub, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
