//! `softctl.Mpc`: the linear MPC of `crates/mpc` (condensed QP, embedded active-set
//! solver or Clarabel) for a problem of any size up to the capacities below.
//!
//! The Rust controller's sizes are const parameters. Python's are known only at run
//! time, so a problem is placed, exactly, into a compiled size with its own input
//! count and room for its states and outputs (see [`build`]): the extra states have
//! zero dynamics and start at zero, the extra outputs have zero weight and no bounds.
//! Neither changes the QP (they only add exact zeros to its sums, in the same order):
//! the plan is the one the controller of the problem's own sizes computes (tested to
//! the bit below). The prediction horizon runs inside the horizon capacity
//! (`MpcSettings::horizon`).

use crate::input_err;
use nalgebra::{SMatrix, SVector};
use softctl_mpc::clarabel_backend::ClarabelQp;
use softctl_mpc::{
    ActiveSet, ActiveSetSettings, DenseQp, Limits, LinearModel, Mpc, MpcSettings, Preview,
    QpSolver, Scaling, SolveInfo, Weights,
};

/// Largest prediction horizon.
pub const HORIZON_MAX: usize = 200;

/// The problem as Python gave it, row-major, in its own sizes.
#[derive(Clone, Debug)]
pub struct Problem {
    pub nx: usize,
    pub nu: usize,
    pub ny: usize,
    pub horizon: usize,
    pub control_horizon: usize,
    pub a: Vec<f64>,
    pub b: Vec<f64>,
    pub c: Vec<f64>,
    pub q: Vec<f64>,
    pub q_terminal: Option<Vec<f64>>,
    pub r: Vec<f64>,
    pub r_du: Vec<f64>,
    pub u_min: Vec<f64>,
    pub u_max: Vec<f64>,
    pub du_max: Vec<f64>,
    pub y_min: Vec<f64>,
    pub y_max: Vec<f64>,
    pub soft_linear: f64,
    pub soft_quadratic: f64,
    pub input_scale: Vec<f64>,
    pub output_scale: Vec<f64>,
    pub max_iter: u32,
}

impl Problem {
    /// The embedded solver's settings: the defaults with the iteration budget.
    fn solver_settings(&self) -> ActiveSetSettings {
        ActiveSetSettings {
            max_iter: self.max_iter,
            ..ActiveSetSettings::default()
        }
    }
}

/// The last QP (solver units; the padding adds no variable or row): `½ zᵀHz + gᵀz`,
/// `lb ≤ z ≤ ub`, `bl ≤ A z ≤ bu`, `z = [ũ₀ … ũ_{N_u−1}, ε]`.
pub struct QpArrays {
    pub n: usize,
    pub m: usize,
    pub h: Vec<f64>,
    pub g: Vec<f64>,
    pub a: Vec<f64>,
    pub lb: Vec<f64>,
    pub ub: Vec<f64>,
    pub bl: Vec<f64>,
    pub bu: Vec<f64>,
}

/// A signal over the horizon, row-major: one value held, or one per step.
#[derive(Clone, Copy, Debug)]
pub enum Signal<'a> {
    /// The same `n` values at every step.
    Held(&'a [f64]),
    /// `horizon × n` values.
    Sequence(&'a [f64]),
}

/// One padded controller, whatever its compiled sizes and solver.
pub trait Engine: Send + Sync {
    /// One step: the `reference` (`ny` wide) and `d` (`nx` wide) over the horizon,
    /// `u_prev` the input applied last. Writes the input into `u`.
    fn step(
        &mut self,
        x0: &[f64],
        u_prev: &[f64],
        reference: Signal<'_>,
        d: Signal<'_>,
        u: &mut [f64],
    ) -> SolveInfo;
    /// The last input returned (before the first step: the box point nearest 0).
    fn last_input(&self, u: &mut [f64]);
    /// The planned inputs (`horizon × nu`) and predicted outputs (`horizon × ny`).
    fn plan(&self, u: &mut [f64], y: &mut [f64]);
    /// The last QP.
    fn qp(&self) -> QpArrays;
}

struct Padded<
    const NX: usize,
    const NU: usize,
    const NY: usize,
    const N: usize,
    const NZ: usize,
    const NM: usize,
    S,
> {
    mpc: Mpc<NX, NU, NY, N, NZ, NM, S>,
    nx: usize,
    ny: usize,
    horizon: usize,
}

/// `rows × cols` row-major `v` in the top-left corner of an `R × C` matrix, `fill` on
/// the rest of the diagonal and zero elsewhere.
fn corner<const R: usize, const C: usize>(
    v: &[f64],
    rows: usize,
    cols: usize,
    fill: f64,
) -> SMatrix<f64, R, C> {
    SMatrix::from_fn(|i, j| {
        if i < rows && j < cols {
            v[i * cols + j]
        } else if i == j {
            fill
        } else {
            0.0
        }
    })
}

fn head<const R: usize>(v: &[f64], fill: f64) -> SVector<f64, R> {
    SVector::from_fn(|i, _| v.get(i).copied().unwrap_or(fill))
}

impl<
        const NX: usize,
        const NU: usize,
        const NY: usize,
        const N: usize,
        const NZ: usize,
        const NM: usize,
        S: QpSolver<NZ, NM> + Send + Sync,
    > Padded<NX, NU, NY, N, NZ, NM, S>
{
    fn new(p: &Problem, solver: S) -> Result<Self, String> {
        let model = LinearModel::<NX, NU, NY> {
            a: corner(&p.a, p.nx, p.nx, 0.0),
            b: corner(&p.b, p.nx, p.nu, 0.0),
            c: corner(&p.c, p.ny, p.nx, 0.0),
        };
        let weights = Weights::<NU, NY> {
            q: corner(&p.q, p.ny, p.ny, 0.0),
            q_terminal: p.q_terminal.as_ref().map(|q| corner(q, p.ny, p.ny, 0.0)),
            r: corner(&p.r, p.nu, p.nu, 0.0),
            r_delta: corner(&p.r_du, p.nu, p.nu, 0.0),
        };
        let limits = Limits::<NU, NY> {
            u_min: head(&p.u_min, -1.0),
            u_max: head(&p.u_max, 1.0),
            du_max: head(&p.du_max, f64::INFINITY),
            y_min: head(&p.y_min, f64::NEG_INFINITY),
            y_max: head(&p.y_max, f64::INFINITY),
            soft_linear: p.soft_linear,
            soft_quadratic: p.soft_quadratic,
        };
        let scaling = Scaling::<NU, NY> {
            input: head(&p.input_scale, 1.0),
            output: head(&p.output_scale, 1.0),
        };
        let settings = MpcSettings {
            horizon: Some(p.horizon),
            control_horizon: Some(p.control_horizon),
            solver: p.solver_settings(),
        };
        let capacity = |e| match e {
            softctl_mpc::MpcError::ConstraintCapacity { needed, capacity } => format!(
                "the problem needs {needed} constraint rows (rate limits and soft output \
                     bounds over the horizon); softctl.Mpc holds {capacity} for its size: \
                     shorten horizon or control_horizon, or bound fewer outputs"
            ),
            softctl_mpc::MpcError::DecisionCapacity { needed, capacity } => format!(
                "the problem needs {needed} decision variables; softctl.Mpc holds \
                     {capacity} for its size: shorten control_horizon"
            ),
            e => e.to_string(),
        };
        let mpc = Mpc::with_solver(&model, &weights, &limits, &scaling, &settings, solver)
            .map_err(capacity)?;
        Ok(Padded {
            mpc,
            nx: p.nx,
            ny: p.ny,
            horizon: p.horizon,
        })
    }
}

impl<
        const NX: usize,
        const NU: usize,
        const NY: usize,
        const N: usize,
        const NZ: usize,
        const NM: usize,
        S: QpSolver<NZ, NM> + Send + Sync,
    > Engine for Padded<NX, NU, NY, N, NZ, NM, S>
{
    fn step(
        &mut self,
        x0: &[f64],
        u_prev: &[f64],
        reference: Signal<'_>,
        d: Signal<'_>,
        u: &mut [f64],
    ) -> SolveInfo {
        let horizon = self.horizon;
        // A held signal goes to the MPC as held; a sequence fills the preview's
        // capacity, its last value repeated past the horizon (never read).
        fn preview<'s, const W: usize, const N: usize>(
            signal: Signal<'_>,
            width: usize,
            horizon: usize,
            storage: &'s mut Option<[SVector<f64, W>; N]>,
        ) -> Preview<'s, SVector<f64, W>, N> {
            match signal {
                Signal::Held(v) => Preview::Held(head(v, 0.0)),
                Signal::Sequence(v) => {
                    Preview::Sequence(storage.insert(core::array::from_fn(|k| {
                        let k = k.min(horizon - 1);
                        head(&v[k * width..(k + 1) * width], 0.0)
                    })))
                }
            }
        }
        let (mut setpoints, mut disturbances) = (None, None);
        let step = self.mpc.step(
            &head(x0, 0.0),
            &head(u_prev, 0.0),
            preview(reference, self.ny, horizon, &mut setpoints),
            preview(d, self.nx, horizon, &mut disturbances),
        );
        u.copy_from_slice(step.u.as_slice());
        step.info
    }

    fn last_input(&self, u: &mut [f64]) {
        u.copy_from_slice(self.mpc.last_safe_input().as_slice());
    }

    fn plan(&self, u: &mut [f64], y: &mut [f64]) {
        let ny = self.ny;
        for k in 0..self.horizon {
            let uk = self.mpc.planned_input(k);
            u[k * NU..(k + 1) * NU].copy_from_slice(uk.as_slice());
            let yk = self.mpc.predicted_output(k + 1);
            y[k * ny..(k + 1) * ny].copy_from_slice(&yk.as_slice()[..ny]);
        }
    }

    fn qp(&self) -> QpArrays {
        let qp: &DenseQp<NZ, NM> = self.mpc.qp();
        let (n, m) = (qp.n, qp.m);
        QpArrays {
            n,
            m,
            h: (0..n).flat_map(|i| qp.h[i][..n].to_vec()).collect(),
            g: qp.f[..n].to_vec(),
            a: (0..m).flat_map(|r| qp.a[r][..n].to_vec()).collect(),
            lb: qp.lb[..n].to_vec(),
            ub: qp.ub[..n].to_vec(),
            bl: qp.bl[..m].to_vec(),
            bu: qp.bu[..m].to_vec(),
        }
    }
}

/// Largest sizes `softctl.Mpc` takes.
pub const NX_MAX: usize = 12;
pub const NU_MAX: usize = 4;
pub const NY_MAX: usize = 4;

/// The largest control horizon for a problem of these sizes.
pub fn control_horizon_max(nx: usize, ny: usize) -> usize {
    if small(nx, ny) {
        50
    } else {
        40
    }
}

fn small(nx: usize, ny: usize) -> bool {
    nx <= 4 && ny <= 2
}

/// Builds the engine for `p` with the named solver.
///
/// The input count is compiled exactly (1–4): the solver's dot products run in four
/// lanes over the decision vector, whose moves are interleaved per input, so an extra
/// input would move every term to another lane and change the rounding. States and
/// outputs are padded to 4 and 2 (small problems, control horizon ≤ 50) or 12 and 4
/// (control horizon ≤ 40). The controller is up to a few MB of inline arrays; it is
/// built on a thread of its own with a large stack, then moved to the heap, so that a
/// caller's small thread stack never has to hold it.
pub fn build(p: &Problem, solver: &str) -> Result<Box<dyn Engine>, String> {
    if !matches!(solver, "embedded" | "clarabel") {
        return Err(format!(
            "solver must be \"embedded\" or \"clarabel\", got {solver:?}"
        ));
    }
    let clarabel = solver == "clarabel";
    let p = p.clone();
    macro_rules! engine {
        ($nx:literal, $nu:literal, $ny:literal, $nc:literal, $nm:literal) => {{
            const NZ: usize = $nu * $nc + $ny;
            if clarabel {
                Box::new(Padded::<$nx, $nu, $ny, HORIZON_MAX, NZ, $nm, _>::new(
                    &p,
                    ClarabelQp::new(),
                )?) as Box<dyn Engine>
            } else {
                Box::new(Padded::<$nx, $nu, $ny, HORIZON_MAX, NZ, $nm, _>::new(
                    &p,
                    ActiveSet::new(p.solver_settings()),
                )?)
            }
        }};
    }
    std::thread::Builder::new()
        .stack_size(64 << 20)
        .spawn(move || -> Result<Box<dyn Engine>, String> {
            Ok(match (small(p.nx, p.ny), p.nu) {
                (true, 1) => engine!(4, 1, 2, 50, 600),
                (true, 2) => engine!(4, 2, 2, 50, 600),
                (true, 3) => engine!(4, 3, 2, 50, 600),
                (true, 4) => engine!(4, 4, 2, 50, 600),
                (false, 1) => engine!(12, 1, 4, 40, 800),
                (false, 2) => engine!(12, 2, 4, 40, 800),
                (false, 3) => engine!(12, 3, 4, 40, 800),
                (false, 4) => engine!(12, 4, 4, 40, 800),
                _ => return Err(format!("input size {} out of 1–{NU_MAX}", p.nu)),
            })
        })
        .map_err(|e| format!("cannot start the setup thread: {e}"))?
        .join()
        .map_err(|_| "the MPC setup failed".to_string())?
}

/// Checks the sizes `p` claims against the capacities, naming the argument.
pub fn check_sizes(p: &Problem) -> pyo3::PyResult<()> {
    let too_big = |name: &str, v: usize, max: usize| {
        input_err(format!(
            "{name} is {v}; softctl.Mpc takes at most {max} (a larger problem needs a Rust \
             Mpc with its own sizes)"
        ))
    };
    if p.nx > NX_MAX {
        return Err(too_big("the state size (a's rows)", p.nx, NX_MAX));
    }
    if p.nu > NU_MAX {
        return Err(too_big("the input size (b's columns)", p.nu, NU_MAX));
    }
    if p.ny > NY_MAX {
        return Err(too_big("the output size (c's rows)", p.ny, NY_MAX));
    }
    if p.horizon == 0 || p.horizon > HORIZON_MAX {
        return Err(input_err(format!(
            "horizon must be an integer in 1–{HORIZON_MAX}, got {}",
            p.horizon
        )));
    }
    let nc_max = control_horizon_max(p.nx, p.ny);
    if p.control_horizon == 0 || p.control_horizon > p.horizon.min(nc_max) {
        return Err(input_err(format!(
            "control_horizon must be an integer in 1–{} (≤ horizon), got {}",
            p.horizon.min(nc_max),
            p.control_horizon
        )));
    }
    Ok(())
}

/// The `softctl.Mpc` class.
pub mod py {
    use super::*;
    use numpy::{PyArray1, PyArray2};
    use pyo3::prelude::*;
    use pyo3::types::PyDict;

    /// A float argument of any shape: (shape, row-major values), NaN refused.
    fn floats(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<(Vec<usize>, Vec<f64>)> {
        let (shape, v) = crate::float_values(name, obj)?;
        if v.iter().any(|x| x.is_nan()) {
            return Err(input_err(format!("{name} must not hold NaN")));
        }
        Ok((shape, v))
    }

    fn finite(name: &str, v: &[f64]) -> PyResult<()> {
        if v.iter().any(|x| !x.is_finite()) {
            return Err(input_err(format!("{name} must be finite")));
        }
        Ok(())
    }

    /// An `rows × cols` matrix; a 1-D argument is one column when `cols == 1` or one
    /// row when `rows == 1`.
    fn matrix_arg(
        name: &str,
        obj: &Bound<'_, PyAny>,
        rows: usize,
        cols: usize,
    ) -> PyResult<Vec<f64>> {
        let (shape, v) = floats(name, obj)?;
        let ok = shape == [rows, cols]
            || (shape.len() == 1 && shape[0] == rows * cols && (rows == 1 || cols == 1));
        if !ok {
            return Err(input_err(format!(
                "{name} must have shape ({rows}, {cols}), got {}",
                shape_text(&shape)
            )));
        }
        finite(name, &v)?;
        Ok(v)
    }

    /// A weight: a scalar (times identity), a vector (the diagonal) or the matrix.
    fn weight_arg(name: &str, obj: &Bound<'_, PyAny>, n: usize) -> PyResult<Vec<f64>> {
        let (shape, v) = floats(name, obj)?;
        finite(name, &v)?;
        let m = match shape.as_slice() {
            [] => (0..n * n)
                .map(|k| if k % (n + 1) == 0 { v[0] } else { 0.0 })
                .collect(),
            [k] if *k == n => (0..n * n)
                .map(|k| {
                    if k % (n + 1) == 0 {
                        v[k / (n + 1)]
                    } else {
                        0.0
                    }
                })
                .collect(),
            [r, c] if *r == n && *c == n => v,
            _ => {
                return Err(input_err(format!(
                    "{name} must be a scalar or have shape ({n},) or ({n}, {n}), got {}",
                    shape_text(&shape)
                )))
            }
        };
        if m.iter().any(|x| *x < 0.0) && (0..n).any(|i| m[i * n + i] < 0.0) {
            return Err(input_err(format!(
                "{name} must not have a negative diagonal"
            )));
        }
        Ok(m)
    }

    /// A per-channel bound: a scalar for all, or one per channel; ±∞ allowed.
    fn bound_arg(name: &str, obj: &Bound<'_, PyAny>, n: usize) -> PyResult<Vec<f64>> {
        let (shape, v) = floats(name, obj)?;
        match shape.as_slice() {
            [] => Ok(vec![v[0]; n]),
            [k] if *k == n => Ok(v),
            _ => Err(input_err(format!(
                "{name} must be a scalar or have shape ({n},), got {}",
                shape_text(&shape)
            ))),
        }
    }

    fn shape_text(shape: &[usize]) -> String {
        match shape {
            [k] => format!("({k},)"),
            s => format!(
                "({})",
                s.iter()
                    .map(|k| k.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        }
    }

    /// A signal over the horizon: one value held (shape `(n,)`, or a scalar when
    /// `n == 1`) or one per step (`(horizon, n)`, or `(horizon,)` when `n == 1`).
    /// Returns whether it is held, and its values.
    fn preview_arg(
        name: &str,
        obj: &Bound<'_, PyAny>,
        n: usize,
        horizon: usize,
    ) -> PyResult<(bool, Vec<f64>)> {
        let (shape, v) = floats(name, obj)?;
        finite(name, &v)?;
        let held = match shape.as_slice() {
            [] if n == 1 => true,
            [k] if *k == n => true,
            [k] if n == 1 && *k == horizon => false,
            [k, m] if *k == horizon && *m == n => false,
            _ => {
                return Err(input_err(format!(
                    "{name} must have shape ({n},) or ({horizon}, {n}), got {}",
                    shape_text(&shape)
                )))
            }
        };
        Ok((held, v))
    }

    type Plan<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>);

    /// Linear MPC with the embedded active-set solver (or Clarabel, for reference) on
    /// `x⁺ = A x + B u + d`, `y = C x`: minimises
    /// `Σ (y_k − r_k)ᵀQ(y_k − r_k) + u_kᵀR u_k + Δu_kᵀR_Δ Δu_k` over `horizon` steps,
    /// moves free for `control_horizon` steps then held, with the input box, rate
    /// limits and soft output bounds. The same Rust code as the shipped controllers.
    #[pyclass(name = "Mpc", module = "softctl._softctl")]
    pub struct PyMpc {
        engine: Box<dyn Engine>,
        p: Problem,
        solver: String,
        /// The last solve, if any.
        last: Option<SolveInfo>,
        solve_time_s: f64,
    }

    #[pymethods]
    impl PyMpc {
        #[new]
        #[pyo3(signature = (
            a, b, q, r, horizon, u_min, u_max, c = None, r_du = None, du_max = None,
            control_horizon = None, solver = "embedded", q_terminal = None, y_min = None,
            y_max = None, soft_linear = 1e4, soft_quadratic = 1.0, input_scale = None,
            output_scale = None, max_iter = 500
        ))]
        #[allow(clippy::too_many_arguments)]
        fn new(
            a: &Bound<'_, PyAny>,
            b: &Bound<'_, PyAny>,
            q: &Bound<'_, PyAny>,
            r: &Bound<'_, PyAny>,
            horizon: i64,
            u_min: &Bound<'_, PyAny>,
            u_max: &Bound<'_, PyAny>,
            c: Option<&Bound<'_, PyAny>>,
            r_du: Option<&Bound<'_, PyAny>>,
            du_max: Option<&Bound<'_, PyAny>>,
            control_horizon: Option<i64>,
            solver: &str,
            q_terminal: Option<&Bound<'_, PyAny>>,
            y_min: Option<&Bound<'_, PyAny>>,
            y_max: Option<&Bound<'_, PyAny>>,
            soft_linear: f64,
            soft_quadratic: f64,
            input_scale: Option<&Bound<'_, PyAny>>,
            output_scale: Option<&Bound<'_, PyAny>>,
            max_iter: i64,
        ) -> PyResult<Self> {
            let (a_shape, _) = floats("a", a)?;
            let nx = match a_shape.as_slice() {
                [r, c] if r == c && *r > 0 => *r,
                s => {
                    return Err(input_err(format!(
                        "a must be square, shape (nx, nx), got {}",
                        shape_text(s)
                    )))
                }
            };
            let (b_shape, _) = floats("b", b)?;
            let nu = match b_shape.as_slice() {
                [r] if *r == nx => 1,
                [r, c] if *r == nx && *c > 0 => *c,
                s => {
                    return Err(input_err(format!(
                        "b must have shape ({nx}, nu), got {}",
                        shape_text(s)
                    )))
                }
            };
            let (ny, c) = match c {
                None => (
                    nx,
                    (0..nx * nx)
                        .map(|k| (k % (nx + 1) == 0) as u8 as f64)
                        .collect(),
                ),
                Some(c) => {
                    let (shape, _) = floats("c", c)?;
                    let ny = match shape.as_slice() {
                        [k] if *k == nx => 1,
                        [r, k] if *k == nx && *r > 0 => *r,
                        s => {
                            return Err(input_err(format!(
                                "c must have shape (ny, {nx}), got {}",
                                shape_text(s)
                            )))
                        }
                    };
                    (ny, matrix_arg("c", c, ny, nx)?)
                }
            };
            let horizon = usize::try_from(horizon)
                .map_err(|_| input_err(format!("horizon must be ≥ 1, got {horizon}")))?;
            let control_horizon = match control_horizon {
                None => horizon.min(control_horizon_max(nx, ny)),
                Some(k) => usize::try_from(k)
                    .map_err(|_| input_err(format!("control_horizon must be ≥ 1, got {k}")))?,
            };
            let zeros = |n: usize| vec![0.0; n * n];
            let vec_or = |name: &str, o: Option<&Bound<'_, PyAny>>, n: usize, fill: f64| match o {
                None => Ok(vec![fill; n]),
                Some(o) => bound_arg(name, o, n),
            };
            let p = Problem {
                nx,
                nu,
                ny,
                horizon,
                control_horizon,
                a: matrix_arg("a", a, nx, nx)?,
                b: matrix_arg("b", b, nx, nu)?,
                c,
                q: weight_arg("q", q, ny)?,
                q_terminal: q_terminal
                    .map(|q| weight_arg("q_terminal", q, ny))
                    .transpose()?,
                r: weight_arg("r", r, nu)?,
                r_du: match r_du {
                    None => zeros(nu),
                    Some(w) => weight_arg("r_du", w, nu)?,
                },
                u_min: bound_arg("u_min", u_min, nu)?,
                u_max: bound_arg("u_max", u_max, nu)?,
                du_max: vec_or("du_max", du_max, nu, f64::INFINITY)?,
                y_min: vec_or("y_min", y_min, ny, f64::NEG_INFINITY)?,
                y_max: vec_or("y_max", y_max, ny, f64::INFINITY)?,
                soft_linear: crate::scalar("soft_linear", soft_linear, false)?,
                soft_quadratic: crate::scalar("soft_quadratic", soft_quadratic, true)?,
                input_scale: vec_or("input_scale", input_scale, nu, 1.0)?,
                output_scale: vec_or("output_scale", output_scale, ny, 1.0)?,
                max_iter: u32::try_from(max_iter)
                    .ok()
                    .filter(|m| *m >= 1)
                    .ok_or_else(|| {
                        input_err(format!(
                            "max_iter must be in 1–{}, got {max_iter}",
                            u32::MAX
                        ))
                    })?,
            };
            for (name, v) in [
                ("input_scale", &p.input_scale),
                ("output_scale", &p.output_scale),
            ] {
                if v.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
                    return Err(input_err(format!("{name} must be finite and > 0")));
                }
            }
            if p.du_max.iter().any(|d| *d <= 0.0) {
                return Err(input_err("du_max must be > 0 (∞ for no rate limit)"));
            }
            check_sizes(&p)?;
            let engine = build(&p, solver).map_err(input_err)?;
            Ok(PyMpc {
                engine,
                p,
                solver: solver.to_string(),
                last: None,
                solve_time_s: 0.0,
            })
        }

        /// The first move of the optimal plan from state `x0`: an array `(nu,)`.
        #[pyo3(signature = (x0, reference, d = None, u_prev = None))]
        fn solve<'py>(
            &mut self,
            py: Python<'py>,
            x0: &Bound<'py, PyAny>,
            reference: &Bound<'py, PyAny>,
            d: Option<&Bound<'py, PyAny>>,
            u_prev: Option<&Bound<'py, PyAny>>,
        ) -> PyResult<Bound<'py, PyArray1<f64>>> {
            let p = &self.p;
            let x0 = matrix_arg("x0", x0, p.nx, 1)?;
            let reference = preview_arg("reference", reference, p.ny, p.horizon)?;
            let d = match d {
                None => (true, vec![0.0; p.nx]),
                Some(d) => preview_arg("d", d, p.nx, p.horizon)?,
            };
            fn signal((held, v): &(bool, Vec<f64>)) -> Signal<'_> {
                if *held {
                    Signal::Held(v)
                } else {
                    Signal::Sequence(v)
                }
            }
            let mut prev = vec![0.0; p.nu];
            match u_prev {
                None => self.engine.last_input(&mut prev),
                Some(u) => prev = matrix_arg("u_prev", u, p.nu, 1)?,
            }
            let mut u = vec![0.0; p.nu];
            let start = std::time::Instant::now();
            let (reference, d) = (signal(&reference), signal(&d));
            self.last = Some(self.engine.step(&x0, &prev, reference, d, &mut u));
            self.solve_time_s = start.elapsed().as_secs_f64();
            Ok(PyArray1::from_vec(py, u))
        }

        /// The last solve: `{"status", "iterations", "solve_time_s"}` (status
        /// `"optimal"`, `"iteration limit"`, `"infeasible"`, `"backend failure"`;
        /// `"not solved"` before the first solve).
        #[getter]
        fn status<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
            use softctl_mpc::SolveStatus as S;
            let d = PyDict::new(py);
            let status = match self.last.map(|i| i.status) {
                None => "not solved",
                Some(S::Optimal) => "optimal",
                Some(S::IterationLimit) => "iteration limit",
                Some(S::Infeasible) => "infeasible",
                Some(S::NonFiniteInput) => "non-finite input",
                Some(_) => "backend failure",
            };
            d.set_item("status", status)?;
            d.set_item("iterations", self.last.map_or(0, |i| i.iterations))?;
            d.set_item("solve_time_s", self.solve_time_s)?;
            Ok(d)
        }

        /// The last plan: the inputs `(horizon, nu)` and predicted outputs
        /// `(horizon, ny)` (`y_1 … y_N`).
        fn plan<'py>(&self, py: Python<'py>) -> PyResult<Plan<'py>> {
            let p = &self.p;
            let (mut u, mut y) = (vec![0.0; p.horizon * p.nu], vec![0.0; p.horizon * p.ny]);
            self.engine.plan(&mut u, &mut y);
            let arr = |v: Vec<f64>, cols: usize| {
                numpy::ndarray::Array2::from_shape_vec((p.horizon, cols), v)
                    .map(|a| numpy::IntoPyArray::into_pyarray(a, py))
                    .map_err(|e| input_err(e.to_string()))
            };
            Ok((arr(u, p.nu)?, arr(y, p.ny)?))
        }

        /// The last QP in solver units (inputs divided by `input_scale`), for another
        /// solver: `½ zᵀHz + gᵀz` subject to `lb ≤ z ≤ ub`, `bl ≤ A z ≤ bu`, with
        /// `z = [u_0, …, u_{N_u−1}, slacks]` (one slack per bounded output).
        fn qp<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
            let q = self.engine.qp();
            let d = PyDict::new(py);
            let arr2 = |v: Vec<f64>, r: usize, c: usize| {
                numpy::ndarray::Array2::from_shape_vec((r, c), v)
                    .map(|a| numpy::IntoPyArray::into_pyarray(a, py))
                    .map_err(|e| input_err(e.to_string()))
            };
            d.set_item("H", arr2(q.h, q.n, q.n)?)?;
            d.set_item("g", PyArray1::from_vec(py, q.g))?;
            d.set_item("A", arr2(q.a, q.m, q.n)?)?;
            d.set_item("lb", PyArray1::from_vec(py, q.lb))?;
            d.set_item("ub", PyArray1::from_vec(py, q.ub))?;
            d.set_item("bl", PyArray1::from_vec(py, q.bl))?;
            d.set_item("bu", PyArray1::from_vec(py, q.bu))?;
            Ok(d)
        }

        /// `(nx, nu, ny)`.
        #[getter]
        fn sizes(&self) -> (usize, usize, usize) {
            (self.p.nx, self.p.nu, self.p.ny)
        }

        #[getter]
        fn horizon(&self) -> usize {
            self.p.horizon
        }

        #[getter]
        fn control_horizon(&self) -> usize {
            self.p.control_horizon
        }

        #[getter]
        fn solver(&self) -> &str {
            &self.solver
        }

        fn __repr__(&self) -> String {
            format!(
                "Mpc(nx={}, nu={}, ny={}, horizon={}, control_horizon={}, solver={:?})",
                self.p.nx,
                self.p.nu,
                self.p.ny,
                self.p.horizon,
                self.p.control_horizon,
                self.solver
            )
        }
    }
}
