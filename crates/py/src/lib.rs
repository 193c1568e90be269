//! The `softctl` Python module (`softctl._softctl`): pyo3 wrappers over the plant
//! models, the closed-loop runner and the control laws (`mpc.rs`: `Mpc`; `adapt.rs`:
//! `Mrac`, `Rls`, `Ilc`; `pso.rs`: `Pso`, `identify_pam`). No logic of its own beyond
//! argument checking and numpy conversion; every error reaches Python as a
//! `ValueError` or `TypeError` naming the argument, never as a panic.

use nalgebra::{SMatrix, SVector};
use numpy::ndarray::Array2;
use numpy::{AllowTypeChange, IntoPyArray, PyArray1, PyArray2, PyArrayLike1, PyArrayLike2};
use pyo3::prelude::*;
use softctl_plant::carr::CarrGeometry;
use softctl_plant::grub::{Grub as GrubModel, GrubParams};
use softctl_plant::king_louie::KingLouie as KingLouieModel;
use softctl_plant::units::rad_to_deg;
use softctl_plant::{simulate_hold, ContinuousAffine, Plant};

mod adapt;
// Public (hidden) for its integration test (`tests/padding.rs`): the padded engine
// against the shipped controllers, without compiling this crate a second time as a
// unit-test harness.
#[doc(hidden)]
pub mod mpc;
mod pso;

/// softctl's exceptions, one family: `Error`, with `InputError` (also a `ValueError`:
/// a wrong argument or scenario, the message names it), `ArgumentTypeError` (also a
/// `TypeError`) and `FileError` (also an `OSError`). Python classes with two bases,
/// defined once per interpreter.
static ERRORS: pyo3::sync::PyOnceLock<[Py<pyo3::types::PyType>; 4]> = pyo3::sync::PyOnceLock::new();

const ERROR_CLASSES: &std::ffi::CStr = c"
class Error(Exception):
    '''Every error softctl raises.'''
    __module__ = 'softctl'

class InputError(Error, ValueError):
    '''A wrong argument or scenario; the message names the argument or the key.'''
    __module__ = 'softctl'

class ArgumentTypeError(Error, TypeError):
    '''An argument of the wrong kind (not numbers where numbers are needed).'''
    __module__ = 'softctl'

class FileError(Error, OSError):
    '''A file that cannot be read or written.'''
    __module__ = 'softctl'
";

fn errors(py: Python<'_>) -> PyResult<&[Py<pyo3::types::PyType>; 4]> {
    ERRORS.get_or_try_init(py, || {
        let globals = pyo3::types::PyDict::new(py);
        py.run(ERROR_CLASSES, Some(&globals), None)?;
        let get = |name: &str| -> PyResult<Py<pyo3::types::PyType>> {
            let class = globals
                .get_item(name)?
                .ok_or_else(|| pyo3::exceptions::PyRuntimeError::new_err(name.to_string()))?;
            Ok(class.cast_into::<pyo3::types::PyType>()?.unbind())
        };
        Ok([
            get("Error")?,
            get("InputError")?,
            get("ArgumentTypeError")?,
            get("FileError")?,
        ])
    })
}

fn family_err(k: usize, message: String) -> PyErr {
    Python::attach(|py| match errors(py) {
        Ok(e) => PyErr::from_type(e[k].bind(py).clone(), message),
        Err(e) => e,
    })
}

/// A `softctl.InputError` (a `ValueError`).
fn input_err(message: impl Into<String>) -> PyErr {
    family_err(1, message.into())
}

/// A `softctl.ArgumentTypeError` (a `TypeError`).
fn type_err(message: impl Into<String>) -> PyErr {
    family_err(2, message.into())
}

/// A `softctl.FileError` (an `OSError`).
fn file_err(message: impl Into<String>) -> PyErr {
    family_err(3, message.into())
}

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
        type_err(format!(
            "{name} must be an array of floats: {}",
            e.value(obj.py())
        ))
    })
}

/// A float argument of any shape: its shape and its values in row-major order. NaN and
/// infinities are kept; each caller says what they mean for its argument.
fn float_values(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<(Vec<usize>, Vec<f64>)> {
    let a: numpy::PyArrayLikeDyn<'_, f64, AllowTypeChange> = float_array(name, obj)?;
    let v = a.as_array();
    Ok((v.shape().to_vec(), v.iter().copied().collect()))
}

/// `ValueError` if `a` is an array whose number of dimensions is not `ndim` (numpy's
/// own conversion would raise a confusing `TypeError`).
fn check_ndim(name: &str, a: &Bound<'_, PyAny>, ndim: usize, expected: &str) -> PyResult<()> {
    if let Ok(shape) = a.getattr("shape").and_then(|s| s.extract::<Vec<usize>>()) {
        if shape.len() != ndim {
            return Err(input_err(format!(
                "{name} must have shape {expected}, got {shape:?}"
            )));
        }
    }
    Ok(())
}

/// A payload argument: finite, in 0–`softctl_cli::robots::MAX_PAYLOAD_KG` kg (the range
/// every entry point accepts).
fn payload_arg(name: &str, v: f64) -> PyResult<f64> {
    let max = softctl_cli::robots::MAX_PAYLOAD_KG;
    if !(v.is_finite() && (0.0..=max).contains(&v)) {
        return Err(input_err(format!(
            "{name} must be a mass in 0–{max} kg, got {v}"
        )));
    }
    Ok(v)
}

/// A non-negative integer argument (a seed, a count) given as a Python int.
fn count_arg(name: &str, v: i64, min: i64) -> PyResult<u64> {
    if v < min {
        return Err(input_err(format!(
            "{name} must be an integer ≥ {min}, got {v}"
        )));
    }
    Ok(v as u64)
}

/// A length-`N` vector argument, checked for shape and finiteness.
fn vector<const N: usize>(name: &str, a: &Vec1<'_>) -> PyResult<SVector<f64, N>> {
    check_ndim(name, a, 1, &format!("({N},)"))?;
    let a: PyArrayLike1<'_, f64, AllowTypeChange> = float_array(name, a)?;
    let v = a.as_array();
    if v.len() != N {
        return Err(input_err(format!(
            "{name} must have shape ({N},), got ({},)",
            v.len()
        )));
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err(input_err(format!("{name} must be finite, got {v}")));
    }
    Ok(SVector::from_iterator(v.iter().copied()))
}

/// An `R × C` matrix argument, checked for shape and finiteness.
fn matrix<const R: usize, const C: usize>(
    name: &str,
    a: &Mat2<'_>,
) -> PyResult<SMatrix<f64, R, C>> {
    check_ndim(name, a, 2, &format!("({R}, {C})"))?;
    let a: PyArrayLike2<'_, f64, AllowTypeChange> = float_array(name, a)?;
    let m = a.as_array();
    if m.shape() != [R, C] {
        return Err(input_err(format!(
            "{name} must have shape ({R}, {C}), got {:?}",
            m.shape()
        )));
    }
    if m.iter().any(|x| !x.is_finite()) {
        return Err(input_err(format!("{name} must be finite")));
    }
    Ok(SMatrix::from_fn(|i, j| m[[i, j]]))
}

/// A finite scalar argument, optionally required positive.
fn scalar(name: &str, v: f64, positive: bool) -> PyResult<f64> {
    if !v.is_finite() || (positive && v <= 0.0) {
        let what = if positive { "finite and > 0" } else { "finite" };
        return Err(input_err(format!("{name} must be {what}, got {v}")));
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
        let payload = payload_arg("payload_kg", payload_kg)?;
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

    /// The state after `dt` s with `u` held: RK4 in substeps of at most 1 ms (the
    /// shipped truth plants' step), the closed loop's plant step.
    fn step<'py>(
        &self,
        py: Python<'py>,
        x: Vec1<'py>,
        u: Vec1<'py>,
        dt: f64,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        plant_step::<_, 4, 2>(py, &self.model, &x, &u, dt)
    }

    /// The first-order model about `(x, u)`: `(A, B, d)` with
    /// `ẋ ≈ A x + B u + d`, exact at `(x, u)` (central differences).
    fn linearize<'py>(&self, py: Python<'py>, x: Vec1<'py>, u: Vec1<'py>) -> PyResult<Affine<'py>> {
        plant_linearize::<_, 4, 2>(py, &self.model, &x, &u)
    }

    /// The state after `duration` s with `u` held, by `steps` RK4 steps.
    #[pyo3(signature = (x0, u, duration, steps = 1000))]
    fn simulate<'py>(
        &self,
        py: Python<'py>,
        x0: Vec1<'py>,
        u: Vec1<'py>,
        duration: f64,
        steps: i64,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (x0, u) = (vector::<4>("x0", &x0)?, vector::<2>("u", &u)?);
        let duration = scalar("duration", duration, true)?;
        let steps = count_arg("steps", steps, 1)? as usize;
        let h = duration / steps as f64;
        if h > GRUB_MAX_STEP {
            return Err(input_err(format!(
                "duration / steps = {h} s: RK4 on the Grub is stable and accurate for steps up to {GRUB_MAX_STEP} s; raise steps to at least {}",
                (duration / GRUB_MAX_STEP).ceil()
            )));
        }
        let model = self.model;
        let x = py.detach(|| simulate_hold(&model, 0.0, &x0, &u, duration, steps));
        if !x.iter().all(|v| v.is_finite()) {
            return Err(input_err(
                "x0, u: the state left the model's range (it is not finite)",
            ));
        }
        Ok(to_py1(py, &x))
    }
}

/// A plant's `step`: the state after `dt` s with `u` held, RK4 in substeps of at most
/// 1 ms; a state that leaves the model's range is an error, never NaN.
fn plant_step<'py, P: Plant<NX, NU>, const NX: usize, const NU: usize>(
    py: Python<'py>,
    model: &P,
    x: &Vec1<'py>,
    u: &Vec1<'py>,
    dt: f64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let (x, u) = (vector::<NX>("x", x)?, vector::<NU>("u", u)?);
    let steps = plant_substeps(dt)?;
    let x = simulate_hold(model, 0.0, &x, &u, dt, steps);
    if !x.iter().all(|v| v.is_finite()) {
        return Err(input_err(
            "x, u: the state left the model's range (it is not finite)",
        ));
    }
    Ok(to_py1(py, &x))
}

/// A plant's `linearize`: `(A, B, d)` about `(x, u)`.
fn plant_linearize<'py, P: Plant<NX, NU>, const NX: usize, const NU: usize>(
    py: Python<'py>,
    model: &P,
    x: &Vec1<'py>,
    u: &Vec1<'py>,
) -> PyResult<Affine<'py>> {
    let (x, u) = (vector::<NX>("x", x)?, vector::<NU>("u", u)?);
    Ok(affine_to_py(
        py,
        &softctl_plant::linearize(model, 0.0, &x, &u),
    ))
}

/// Substeps of at most 1 ms for a plant `step` of `dt` s (finite, 0 < dt ≤ 60 s).
fn plant_substeps(dt: f64) -> PyResult<usize> {
    if !(dt.is_finite() && dt > 0.0 && dt <= 60.0) {
        return Err(input_err(format!("dt must be in (0, 60] s, got {dt}")));
    }
    Ok((dt / 1e-3).ceil().max(1.0) as usize)
}

/// Largest RK4 step `Grub.simulate` takes, s (assumed: the stiffest mode, the ±120°
/// end stop of 200 N·m/rad on the unloaded link's 0.008 kg·m², is ≈160 rad/s, and RK4
/// is stable for `h ω < 2.8`; 0.01 s keeps a margin and the 1 kHz truth's accuracy
/// within 1e-6 rad over a step response).
const GRUB_MAX_STEP: f64 = 0.01;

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
        let m = payload_arg("payload_kg", payload_kg)?;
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

    /// The state after `dt` s with `u` held: RK4 in substeps of at most 1 ms (the
    /// shipped truth plants' step), the closed loop's plant step.
    fn step<'py>(
        &self,
        py: Python<'py>,
        x: Vec1<'py>,
        u: Vec1<'py>,
        dt: f64,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        plant_step::<_, 16, 8>(py, &self.model, &x, &u, dt)
    }

    /// The first-order model about `(x, u)`: `(A, B, d)` with
    /// `ẋ ≈ A x + B u + d`, exact at `(x, u)` (central differences).
    fn linearize<'py>(&self, py: Python<'py>, x: Vec1<'py>, u: Vec1<'py>) -> PyResult<Affine<'py>> {
        plant_linearize::<_, 16, 8>(py, &self.model, &x, &u)
    }

    /// The arm as URDF text.
    fn urdf(&self) -> PyResult<String> {
        let mut s = String::new();
        self.model
            .write_urdf(&mut s)
            .map_err(|e| input_err(format!("URDF export failed: {e}")))?;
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
        .map_err(|e| input_err(format!("lengths: {e}")))?;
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
            let finite =
                z.a.iter()
                    .chain(z.b.iter())
                    .chain(z.d.iter())
                    .all(|v| v.is_finite());
            if !finite {
                return Err(input_err(format!(
                    "dt: e^(A·dt) overflows for dt = {dt} (‖A‖·dt too large for doubles)"
                )));
            }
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
        _ => Err(input_err(format!(
            "a, b: supported (states, inputs) are (1,1) (2,1) (2,2) (4,1) (4,2) (8,4) (16,8), got ({nx},{nu})"
        ))),
    }
}

/// A run's memory as `{topic: {field: array}}`.
fn channels_to_py<'py>(
    py: Python<'py>,
    memory: &softctl_cli::engine::Memory,
) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
    let d = pyo3::types::PyDict::new(py);
    for (i, topic) in memory.topics().iter().enumerate() {
        let fields = pyo3::types::PyDict::new(py);
        for (name, _) in &topic.fields {
            let col = memory.column(i, name).unwrap_or_default();
            fields.set_item(name, PyArray1::from_vec(py, col))?;
        }
        d.set_item(&topic.name, fields)?;
    }
    Ok(d)
}

/// The error of a run as the Python exception a caller expects: a wrong scenario is a
/// `ValueError`, a log that cannot be written an `OSError`.
fn run_error(e: softctl_cli::RunError) -> PyErr {
    match e {
        softctl_cli::RunError::Scenario(e) => input_err(e.to_string()),
        other => file_err(other.to_string()),
    }
}

/// How Python runs a scenario: with or without a log, every tick kept (a `Run`'s
/// channels are its ticks).
fn run_options(log: bool) -> softctl_cli::RunOptions {
    softctl_cli::RunOptions {
        no_log: !log,
        keep_ticks: true,
        ..Default::default()
    }
}

/// Runs a scenario (a `ScenarioFile`) with or without a log, the GIL released.
fn run_file(
    py: Python<'_>,
    file: &softctl_cli::ScenarioFile,
    log: bool,
) -> PyResult<softctl_cli::RunOutput> {
    let options = run_options(log);
    py.detach(|| softctl_cli::run(file, &options))
        .map_err(run_error)
}

/// A run as a dict: `name`, `robot`, `controller`, `t`, `channels` (`{topic: {field:
/// array}}`), `metrics` (angles in rad), `log` (the MCAP path or None), `scenario`
/// (the scenario as TOML text).
fn run_to_py<'py>(
    py: Python<'py>,
    file: &softctl_cli::ScenarioFile,
    out: &softctl_cli::RunOutput,
) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
    let d = pyo3::types::PyDict::new(py);
    d.set_item("name", &out.name)?;
    d.set_item("robot", out.robot.name())?;
    d.set_item("controller", out.controller)?;
    d.set_item("t", PyArray1::from_slice(py, out.memory.t()))?;
    d.set_item("channels", channels_to_py(py, &out.memory)?)?;
    let metrics = pyo3::types::PyDict::new(py);
    for (k, v) in &out.metrics.0 {
        metrics.set_item(k, *v)?;
    }
    d.set_item("metrics", metrics)?;
    d.set_item("log", out.log.as_ref().map(|p| p.display().to_string()))?;
    d.set_item("scenario", file.to_toml())?;
    Ok(d)
}

/// Runs a scenario given as a path (a file, or a shipped scenario's name such as
/// `"grub/default"`) or as TOML text, and returns it as a dict (see the package's
/// `run`, which wraps it). `log=False` writes no MCAP file.
#[pyfunction]
#[pyo3(signature = (scenario, log = true, overrides = None))]
fn run_scenario<'py>(
    py: Python<'py>,
    scenario: &str,
    log: bool,
    overrides: Option<Vec<String>>,
) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
    let file = scenario_file(scenario, overrides)?;
    let out = run_file(py, &file, log)?;
    run_to_py(py, &file, &out)
}

/// A scenario file from a path, a shipped name or TOML text, with `overrides`.
fn scenario_file(
    scenario: &str,
    overrides: Option<Vec<String>>,
) -> PyResult<softctl_cli::ScenarioFile> {
    let sets: Vec<softctl_cli::Override> = overrides
        .unwrap_or_default()
        .iter()
        .map(|s| {
            s.parse()
                .map_err(|e: String| input_err(format!("overrides: {e}")))
        })
        .collect::<PyResult<_>>()?;
    let looks_like_toml = scenario.contains('\n') || scenario.contains('=');
    if looks_like_toml {
        softctl_cli::ScenarioFile::parse(scenario, &sets)
    } else {
        softctl_cli::ScenarioFile::load(scenario, &sets)
    }
    .map_err(|e| input_err(e.to_string()))
}

/// Runs several scenarios in parallel in Rust (the GIL released), returning their
/// dicts in order; a failed run raises the first error.
#[pyfunction]
#[pyo3(signature = (scenarios, log = true, jobs = None))]
fn run_many_scenarios<'py>(
    py: Python<'py>,
    scenarios: Vec<String>,
    log: bool,
    jobs: Option<usize>,
) -> PyResult<Vec<Bound<'py, pyo3::types::PyDict>>> {
    let files: Vec<softctl_cli::ScenarioFile> = scenarios
        .iter()
        .map(|s| scenario_file(s, None))
        .collect::<PyResult<_>>()?;
    let jobs = jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if jobs == 0 {
        return Err(input_err("jobs must be ≥ 1"));
    }
    let options = run_options(log);
    let results = py.detach(|| softctl_cli::run_many(&files, &options, jobs, &|_, _| {}));
    files
        .iter()
        .zip(results)
        .map(|(f, r)| run_to_py(py, f, &r.map_err(run_error)?))
        .collect()
}

/// A scenario's controller alone: `step(t, y, reference=None)` returns the input and
/// the status, as the scenario runner would have them, for a plant or robot the caller
/// drives.
#[pyclass(module = "softctl._softctl")]
struct Controller {
    inner: std::sync::Mutex<Box<dyn softctl_cli::robots::AnyController>>,
    robot: String,
    kind: String,
    /// The last `step`'s Rust time (the controller's tick alone), s, as f64 bits.
    step_time: std::sync::atomic::AtomicU64,
}

type Guard<'a> = std::sync::MutexGuard<'a, Box<dyn softctl_cli::robots::AnyController>>;

impl Controller {
    fn lock(&self) -> PyResult<Guard<'_>> {
        self.inner.lock().map_err(|_| {
            pyo3::exceptions::PyRuntimeError::new_err("the controller's lock is poisoned")
        })
    }
}

#[pymethods]
impl Controller {
    /// `(ny, nu, nr)`: measurements, inputs and reference channels.
    #[getter]
    fn sizes(&self) -> PyResult<(usize, usize, usize)> {
        Ok(self.lock()?.sizes())
    }

    /// The controller's sample time, s.
    #[getter]
    fn dt(&self) -> PyResult<f64> {
        Ok(self.lock()?.dt())
    }

    /// `(robot, controller kind)`.
    #[getter]
    fn name(&self) -> (String, String) {
        (self.robot.clone(), self.kind.clone())
    }

    /// Names of the status fields `step` returns.
    #[getter]
    fn fields(&self) -> PyResult<Vec<&'static str>> {
        Ok(self.lock()?.fields().iter().map(|(n, _)| *n).collect())
    }

    /// One tick at time `t` (s) from the measurement `y` (ny,), with the reference
    /// held at `reference` (nr,) or, when None, the scenario's own reference at `t`.
    /// Returns `(u, status)`: the input (nu,) and a dict of the status fields.
    #[pyo3(signature = (t, y, reference = None))]
    fn step<'py>(
        &self,
        py: Python<'py>,
        t: f64,
        y: Vec1<'py>,
        reference: Option<Vec1<'py>>,
    ) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, pyo3::types::PyDict>)> {
        if !t.is_finite() {
            return Err(input_err("t must be finite"));
        }
        let y: Vec<f64> = float_array("y", &y)?;
        let r: Option<Vec<f64>> = match reference {
            Some(r) => Some(float_array("reference", &r)?),
            None => None,
        };
        let mut c = self.lock()?;
        let (ny, nu, nr) = c.sizes();
        if y.len() != ny {
            return Err(input_err(format!(
                "y must have shape ({ny},), got ({},)",
                y.len()
            )));
        }
        if let Some(r) = &r {
            if r.len() != nr || !r.iter().all(|v| v.is_finite()) {
                return Err(input_err(format!(
                    "reference must have shape ({nr},) and be finite"
                )));
            }
        }
        let mut u = vec![0.0; nu];
        let mut status = vec![0.0; c.fields().len()];
        let start = std::time::Instant::now();
        c.step(t, &y, r.as_deref(), &mut u, &mut status);
        let elapsed = start.elapsed().as_secs_f64();
        self.step_time
            .store(elapsed.to_bits(), std::sync::atomic::Ordering::Relaxed);
        let d = pyo3::types::PyDict::new(py);
        for ((name, _), v) in c.fields().iter().zip(&status) {
            d.set_item(*name, *v)?;
        }
        Ok((PyArray1::from_vec(py, u), d))
    }

    /// The last `step`'s controller tick alone (without the argument conversion), s.
    #[getter]
    fn step_time_s(&self) -> f64 {
        f64::from_bits(self.step_time.load(std::sync::atomic::Ordering::Relaxed))
    }

    /// Back to the state right after construction (θ included).
    fn reset(&self) -> PyResult<()> {
        self.lock()?.reset();
        Ok(())
    }

    /// MRAC's θ, one row of parameters per link (None without MRAC).
    #[getter]
    fn theta<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, numpy::PyArray2<f64>>>> {
        Ok(self.lock()?.theta().map(|rows| {
            let (n, m) = (rows.len(), rows.first().map_or(0, Vec::len));
            Array2::from_shape_fn((n, m), |(i, j)| rows[i][j]).into_pyarray(py)
        }))
    }
}

/// The controller of a scenario (a path, a shipped name or TOML text), built as a run
/// builds it.
#[pyfunction]
#[pyo3(signature = (scenario, overrides = None))]
fn controller(
    py: Python<'_>,
    scenario: &str,
    overrides: Option<Vec<String>>,
) -> PyResult<Controller> {
    let file = scenario_file(scenario, overrides)?;
    let c = py
        .detach(|| softctl_cli::robots::controller(&file))
        .map_err(run_error)?;
    Ok(Controller {
        inner: std::sync::Mutex::new(c),
        robot: file.scenario.robot.name().to_string(),
        kind: file.scenario.controller.kind.name().to_string(),
        step_time: std::sync::atomic::AtomicU64::new(0),
    })
}

/// Reads an MCAP log: `{"topics": {topic: {"t": array, field: array}}, "messages": n,
/// "damage": None or what stopped the reading}`. A log cut short reads up to the cut.
#[pyfunction]
fn read_log_file<'py>(
    py: Python<'py>,
    path: std::path::PathBuf,
) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
    let contents = py
        .detach(|| softctl_cli::log::read_log(&path))
        .map_err(|e| match e {
            softctl_cli::log::LogError::Io { .. } => file_err(e.to_string()),
            other => input_err(format!("path: {other}")),
        })?;
    let d = pyo3::types::PyDict::new(py);
    let topics = pyo3::types::PyDict::new(py);
    for (name, data) in contents.topics {
        let fields = pyo3::types::PyDict::new(py);
        fields.set_item("t", PyArray1::from_vec(py, data.t))?;
        for (f, v) in data.fields {
            fields.set_item(f, PyArray1::from_vec(py, v))?;
        }
        topics.set_item(name, fields)?;
    }
    d.set_item("topics", topics)?;
    d.set_item("messages", contents.messages)?;
    d.set_item("damage", contents.damage)?;
    Ok(d)
}

/// Runs a sweep (a file or sweep TOML text) and returns its table as `(columns,
/// rows)` of strings, the GIL released.
#[pyfunction]
#[pyo3(signature = (sweep, jobs = None))]
fn sweep_table(
    py: Python<'_>,
    sweep: &str,
    jobs: Option<usize>,
) -> PyResult<(Vec<String>, Vec<Vec<String>>)> {
    use softctl_cli::sweep::Sweep;
    let parsed = if sweep.contains('\n') || sweep.contains('=') {
        Sweep::parse(sweep, "<sweep>", std::path::Path::new(""))
    } else {
        Sweep::load(std::path::Path::new(sweep))
    }
    .map_err(|e| input_err(format!("sweep: {e}")))?;
    if jobs == Some(0) {
        return Err(input_err("jobs must be ≥ 1"));
    }
    let table = py
        .detach(|| parsed.run(None, jobs))
        .map_err(|e| input_err(format!("sweep: {e}")))?;
    Ok((table.columns, table.rows))
}

/// A discrete ISA PID (`softctl_adapt::pid`), the one paper B's baseline and the Grub's
/// PID stack use: `u = K_c (e + (1/T_i)∫e + T_d de/dt)`, derivative filtered (`T_d/N`),
/// on the measurement by default, output limited, back-calculation anti-windup.
#[pyclass(module = "softctl._softctl")]
struct Pid {
    inner: softctl_adapt::pid::Pid,
}

#[pymethods]
impl Pid {
    #[new]
    #[pyo3(signature = (kc, ti, td, dt, output_min = f64::NEG_INFINITY, output_max = f64::INFINITY,
                        derivative_filter_n = 10.0, derivative_on_measurement = true,
                        anti_windup = "back-calculation", tracking_time = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        kc: f64,
        ti: f64,
        td: f64,
        dt: f64,
        output_min: f64,
        output_max: f64,
        derivative_filter_n: f64,
        derivative_on_measurement: bool,
        anti_windup: &str,
        tracking_time: Option<f64>,
    ) -> PyResult<Self> {
        use softctl_adapt::pid::{AntiWindup, IsaGains, PidSettings};
        let anti_windup = match anti_windup {
            "none" => AntiWindup::None,
            "conditional" => AntiWindup::Conditional,
            "back-calculation" => AntiWindup::BackCalculation { tracking_time },
            other => {
                return Err(input_err(format!(
                    "anti_windup must be \"none\", \"conditional\" or \"back-calculation\", got {other:?}"
                )))
            }
        };
        let settings = PidSettings {
            gains: IsaGains { kc, ti, td },
            dt,
            derivative_filter_n,
            derivative_on_measurement,
            output_min,
            output_max,
            anti_windup,
        };
        let inner = softctl_adapt::pid::Pid::new(settings).map_err(|e| input_err(e.to_string()))?;
        Ok(Pid { inner })
    }

    /// One step: the output for `setpoint` and `measurement`, and whether it was
    /// `"ok"`, `"saturated"` or `"held"` (a NaN or infinite input holds the last output).
    fn step(&mut self, setpoint: f64, measurement: f64) -> (f64, &'static str) {
        use softctl_adapt::StepStatus;
        let out = self.inner.step(setpoint, measurement);
        let status = match out.status {
            StepStatus::Ok => "ok",
            StepStatus::Saturated => "saturated",
            _ => "held",
        };
        (out.u, status)
    }

    /// Back to the state right after construction.
    fn reset(&mut self) {
        self.inner.reset();
    }

    /// The integral term, output units (settable, e.g. for a bumpless start).
    #[getter]
    fn integral(&self) -> f64 {
        self.inner.integral()
    }

    #[setter]
    fn set_integral(&mut self, value: f64) -> PyResult<()> {
        if !value.is_finite() {
            return Err(input_err(format!("integral must be finite, got {value}")));
        }
        self.inner.set_integral(value);
        Ok(())
    }
}

/// A point of [`sweep_points`]: its table cells, its base and its `key=value`
/// overrides.
type PointTexts = (Vec<String>, String, Vec<String>);

/// A sweep's points for running elsewhere: `(keys, points)`, per point `(cells, base,
/// overrides)`: its swept keys' table cells, its base as the sweep names it (a shipped
/// name, or a path resolved against the sweep file) and its `key=value` texts.
#[pyfunction]
fn sweep_points(sweep: &str) -> PyResult<(Vec<String>, Vec<PointTexts>)> {
    use softctl_cli::sweep::Sweep;
    let parsed = if sweep.contains('\n') || sweep.contains('=') {
        Sweep::parse(sweep, "<sweep>", std::path::Path::new(""))
    } else {
        Sweep::load(std::path::Path::new(sweep))
    }
    .map_err(|e| input_err(format!("sweep: {e}")))?;
    let points = (0..parsed.points.len())
        .map(|i| {
            (
                parsed.cells(i),
                parsed.points[i].base.display().to_string(),
                parsed.override_texts(i),
            )
        })
        .collect();
    Ok((parsed.keys.clone(), points))
}

/// The shipped scenarios as `[(name, summary)]`.
#[pyfunction]
fn scenarios() -> Vec<(String, String)> {
    softctl_cli::shipped::SHIPPED
        .iter()
        .map(|(p, t)| {
            (
                p.trim_end_matches(".toml").to_string(),
                softctl_cli::shipped::summary(t),
            )
        })
        .collect()
}

/// A Grub run as the dict of numpy arrays and metrics `run_grub` returns.
fn grub_run_to_py<'py>(
    py: Python<'py>,
    r: &softctl_cli::RunOutput,
) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
    use softctl_cli::engine::{CONTROLLER, INPUT, REFERENCE, STATE};
    let col = |topic: usize, f: &str| r.memory.column(topic, f).unwrap_or_default();
    let d = pyo3::types::PyDict::new(py);
    d.set_item("controller", r.controller)?;
    d.set_item("t", PyArray1::from_slice(py, r.memory.t()))?;
    d.set_item(
        "q_goal",
        PyArray1::from_vec(py, col(REFERENCE, "q_goal_rad")),
    )?;
    d.set_item("q", PyArray1::from_vec(py, col(STATE, "q_rad")))?;
    d.set_item(
        "q_ref",
        PyArray1::from_vec(py, col(CONTROLLER, "q_ref_rad")),
    )?;
    d.set_item(
        "omega",
        PyArray1::from_vec(py, col(CONTROLLER, "omega_rad_s2")),
    )?;
    d.set_item(
        "inertia_estimate",
        PyArray1::from_vec(py, col(CONTROLLER, "inertia_estimate_kg_m2")),
    )?;
    let n = r.memory.len();
    let x = Array2::from_shape_fn((n, 4), |(k, j)| r.memory.row(STATE, k)[j]);
    d.set_item("x", x.into_pyarray(py))?;
    let u = Array2::from_shape_fn((n, 2), |(k, j)| r.memory.row(INPUT, k)[j]);
    d.set_item("u", u.into_pyarray(py))?;
    let m = |k: &str| r.metrics.get(k).unwrap_or(f64::NAN);
    d.set_item("rms_deg", rad_to_deg(m("rms_error_rad")))?;
    d.set_item("goal_error_deg", rad_to_deg(m("goal_error_rad")))?;
    d.set_item("rise_time_s", m("rise_time_s"))?;
    d.set_item("solver_failures", m("solver_failures") as usize)?;
    Ok(d)
}

/// The built-in default scenario with `seed`, logged to `mcap_path` if given.
fn default_grub(
    seed: u64,
    mcap_path: Option<std::path::PathBuf>,
) -> PyResult<softctl_cli::ScenarioFile> {
    let text = softctl_cli::shipped::find(softctl_cli::shipped::GRUB_DEFAULT)
        .expect("the default scenario is shipped")
        .1;
    let mut file =
        softctl_cli::ScenarioFile::parse(text, &[]).map_err(|e| input_err(e.to_string()))?;
    file.scenario.seed = seed;
    file.scenario.log.path = mcap_path;
    Ok(file)
}

/// The built-in default closed-loop run (the Grub with 3 lb under nominal MPC); see
/// [`run_grub`] for what it returns.
#[pyfunction]
#[pyo3(signature = (seed = 1, mcap_path = None))]
fn run_default<'py>(
    py: Python<'py>,
    seed: i64,
    mcap_path: Option<std::path::PathBuf>,
) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
    let log = mcap_path.is_some();
    let file = default_grub(count_arg("seed", seed, 0)?, mcap_path)?;
    let r = run_file(py, &file, log)?;
    grub_run_to_py(py, &r)
}

/// One closed-loop Grub run (paper A) with `controller` one of `"pid"`, `"mpc"`,
/// `"mrac-mpc"` (Ω in the prediction model, Eq 7) or `"mrac-input"` (Eq 12): the
/// default scenario with these keys changed. Returns a dict of numpy arrays `t`,
/// `q_goal`, `q`, `q_ref` (rad), `x` (n × 4), `u` (n × 2, Pa), `omega`,
/// `inertia_estimate` (NaN unless `rls_initial_inertia` is given), and the metrics
/// `rms_deg`, `goal_error_deg`, `rise_time_s`, `solver_failures`.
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
    seed: i64,
    rls_initial_inertia: Option<f64>,
    mcap_path: Option<std::path::PathBuf>,
) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
    use softctl_cli::scenario::{ControllerKind, GoalRow, RlsSection};
    let seed = count_arg("seed", seed, 0)?;
    let payload_kg = payload_arg("payload_kg", payload_kg)?;
    let kind = match controller {
        "pid" => ControllerKind::Pid,
        "mpc" => ControllerKind::Mpc,
        "mrac-mpc" => ControllerKind::MracMpc,
        "mrac-input" => ControllerKind::MracInput,
        other => {
            return Err(input_err(format!(
                "controller must be one of \"pid\", \"mpc\", \"mrac-mpc\", \"mrac-input\", got {other:?}"
            )))
        }
    };
    let link = softctl_plant::grub::GrubParams::default().link_inertia;
    if !(model_inertia.is_finite() && model_inertia >= link) {
        return Err(input_err(format!(
            "model_inertia: must be at least the bare link's {link:.4} kg·m², got {model_inertia}"
        )));
    }
    let log = mcap_path.is_some();
    let mut file = default_grub(seed, mcap_path)?;
    let s = &mut file.scenario;
    s.controller.kind = kind;
    if kind == ControllerKind::Pid {
        s.controller.mpc = None;
        s.rates.control_dt_s = None;
    }
    s.plant.payload_lb = None;
    s.plant.payload_kg = Some(payload_kg);
    s.model.inertia_kg_m2 = Some(model_inertia);
    if let Some(g) = goals_deg {
        s.reference.goals_deg = Some(g.into_iter().map(GoalRow::One).collect());
    }
    s.reference.hold_s = Some(hold_s);
    s.controller.rls = rls_initial_inertia.map(|i| RlsSection {
        initial_inertia_kg_m2: i,
    });
    let r = run_file(py, &file, log)?;
    grub_run_to_py(py, &r)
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
    m.add_function(wrap_pyfunction!(run_scenario, m)?)?;
    m.add_function(wrap_pyfunction!(scenarios, m)?)?;
    m.add_function(wrap_pyfunction!(run_many_scenarios, m)?)?;
    m.add_function(wrap_pyfunction!(controller, m)?)?;
    m.add_function(wrap_pyfunction!(read_log_file, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_table, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_points, m)?)?;
    m.add_class::<Pid>()?;
    m.add_class::<mpc::py::PyMpc>()?;
    m.add_class::<adapt::Mrac>()?;
    m.add_class::<adapt::Rls>()?;
    m.add_class::<adapt::Ilc>()?;
    m.add_class::<pso::Pso>()?;
    m.add_function(wrap_pyfunction!(pso::identify_pam, m)?)?;
    m.add_class::<Controller>()?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    let [error, input, kind, file] = errors(m.py())?;
    m.add("Error", error.bind(m.py()))?;
    m.add("InputError", input.bind(m.py()))?;
    m.add("ArgumentTypeError", kind.bind(m.py()))?;
    m.add("FileError", file.bind(m.py()))?;
    Ok(())
}
