import os
from typing import Any, Callable, Dict, Optional, Sequence, Tuple, Union, final

import numpy as np
import numpy.typing as npt

_ArrayLike = npt.ArrayLike
_F64 = npt.NDArray[np.float64]

__all__ = ["Grub", "KingLouie", "carr_lengths", "carr_angles", "zoh", "run_default", "run_grub", "run_scenario", "scenarios", "run_many_scenarios", "controller", "read_log_file", "sweep_table", "sweep_points", "Pid", "Mpc", "Mrac", "Rls", "Ilc", "Pso", "identify_pam", "Controller", "__version__", "Error", "InputError", "ArgumentTypeError", "FileError"]

__version__: str

@final
class Grub:
    """Paper A's 1-DoF inflatable inverted pendulum. State [q̇, q, p⁺, p⁻], input [p⁺_des, p⁻_des] (Pa)."""

    def __new__(cls, payload_kg: float = ...) -> "Grub": ...
    @property
    def payload_kg(self) -> float: ...
    @property
    def inertia(self) -> float: ...
    def derivative(self, x: _ArrayLike, u: _ArrayLike) -> _F64: ...
    def paper_form(self, x: _ArrayLike) -> Tuple[_F64, _F64, _F64]: ...
    def simulate(self, x0: _ArrayLike, u: _ArrayLike, duration: float, steps: int = 1000) -> _F64: ...
    def step(self, x: _ArrayLike, u: _ArrayLike, dt: float) -> _F64: ...
    def linearize(self, x: _ArrayLike, u: _ArrayLike) -> Tuple[_F64, _F64, _F64]: ...

@final
class KingLouie:
    """Paper A's 4-DoF inflatable arm. State [q̇₁…₄, q₁…₄, p⁺₁…₄, p⁻₁…₄], input [p⁺_des, p⁻_des] (Pa)."""

    def __new__(cls, payload_kg: float = 0.0) -> "KingLouie": ...
    payload_kg: float
    def mass_matrix(self, q: _ArrayLike) -> _F64: ...
    def gravity(self, q: _ArrayLike) -> _F64: ...
    def end_effector(self, q: _ArrayLike) -> _F64: ...
    def derivative(self, x: _ArrayLike, u: _ArrayLike) -> _F64: ...
    def paper_form(self, x: _ArrayLike) -> Tuple[_F64, _F64, _F64]: ...
    def step(self, x: _ArrayLike, u: _ArrayLike, dt: float) -> _F64: ...
    def linearize(self, x: _ArrayLike, u: _ArrayLike) -> Tuple[_F64, _F64, _F64]: ...
    def urdf(self) -> str: ...

def carr_lengths(theta: _ArrayLike) -> _F64: ...
def carr_angles(lengths: _ArrayLike) -> _F64: ...
def zoh(a: _ArrayLike, b: _ArrayLike, d: _ArrayLike, dt: float) -> Tuple[_F64, _F64, _F64]: ...
def run_default(seed: int = 1, mcap_path: Optional[Union[str, os.PathLike[str]]] = None) -> Dict[str, Any]: ...
def run_grub(
    controller: str = "mpc",
    payload_kg: float = ...,
    model_inertia: float = 0.1,
    goals_deg: Optional[Sequence[float]] = None,
    hold_s: float = 10.0,
    seed: int = 1,
    rls_initial_inertia: Optional[float] = None,
    mcap_path: Optional[Union[str, os.PathLike[str]]] = None,
) -> Dict[str, Any]: ...
def run_scenario(scenario: str, log: bool = True, overrides: Optional[Sequence[str]] = None) -> Dict[str, Any]: ...
def scenarios() -> list[Tuple[str, str]]: ...
def run_many_scenarios(scenarios: Sequence[str], log: bool = True, jobs: Optional[int] = None) -> list[Dict[str, Any]]: ...
def read_log_file(path: Union[str, os.PathLike[str]]) -> Dict[str, Any]: ...
def controller(scenario: str, overrides: Optional[Sequence[str]] = None) -> Controller: ...

@final
class Controller:
    """A scenario's controller alone, stepped by the caller."""

    @property
    def sizes(self) -> Tuple[int, int, int]: ...
    @property
    def dt(self) -> float: ...
    @property
    def name(self) -> Tuple[str, str]: ...
    @property
    def fields(self) -> list[str]: ...
    @property
    def theta(self) -> Optional[_F64]: ...
    def step(self, t: float, y: _ArrayLike, reference: Optional[_ArrayLike] = None) -> Tuple[_F64, Dict[str, float]]: ...
    @property
    def step_time_s(self) -> float: ...
    def reset(self) -> None: ...
def sweep_table(sweep: str, jobs: Optional[int] = None) -> Tuple[list[str], list[list[str]]]: ...
def sweep_points(sweep: str) -> Tuple[list[str], list[Tuple[list[str], str, list[str]]]]: ...

class Error(Exception):
    """Every error softctl raises."""

class InputError(Error, ValueError):
    """A wrong argument or scenario; the message names the argument or the key."""

class ArgumentTypeError(Error, TypeError):
    """An argument of the wrong kind."""

class FileError(Error, OSError):
    """A file that cannot be read or written."""

@final
class Pid:
    """A discrete ISA PID (paper B's baseline): u = Kc (e + 1/Ti ∫e + Td de/dt)."""
    def __new__(
        cls,
        kc: float,
        ti: float,
        td: float,
        dt: float,
        output_min: float = ...,
        output_max: float = ...,
        derivative_filter_n: float = 10.0,
        derivative_on_measurement: bool = True,
        anti_windup: str = "back-calculation",
        tracking_time: Optional[float] = None,
    ) -> "Pid": ...
    def step(self, setpoint: float, measurement: float) -> Tuple[float, str]: ...
    def reset(self) -> None: ...
    integral: float

@final
class Mpc:
    """Linear MPC (condensed QP; the embedded active-set solver or Clarabel) on
    x⁺ = A x + B u + d, y = C x, up to 12 states, 4 inputs, 4 outputs, horizon 200."""
    def __new__(
        cls,
        a: _ArrayLike,
        b: _ArrayLike,
        q: _ArrayLike,
        r: _ArrayLike,
        horizon: int,
        u_min: _ArrayLike,
        u_max: _ArrayLike,
        c: Optional[_ArrayLike] = None,
        r_du: Optional[_ArrayLike] = None,
        du_max: Optional[_ArrayLike] = None,
        control_horizon: Optional[int] = None,
        solver: str = "embedded",
        q_terminal: Optional[_ArrayLike] = None,
        y_min: Optional[_ArrayLike] = None,
        y_max: Optional[_ArrayLike] = None,
        soft_linear: float = 10000.0,
        soft_quadratic: float = 1.0,
        input_scale: Optional[_ArrayLike] = None,
        output_scale: Optional[_ArrayLike] = None,
        max_iter: int = 500,
    ) -> "Mpc": ...
    def solve(
        self,
        x0: _ArrayLike,
        reference: _ArrayLike,
        d: Optional[_ArrayLike] = None,
        u_prev: Optional[_ArrayLike] = None,
    ) -> _F64: ...
    @property
    def status(self) -> Dict[str, Any]: ...
    def plan(self) -> Tuple[_F64, _F64]: ...
    def qp(self) -> Dict[str, _F64]: ...
    @property
    def sizes(self) -> Tuple[int, int, int]: ...
    @property
    def horizon(self) -> int: ...
    @property
    def control_horizon(self) -> int: ...
    @property
    def solver(self) -> str: ...

@final
class Mrac:
    """Paper A's MRAC (Eq 8–11): J parameters for each of L joints."""
    def __new__(
        cls,
        gamma: _ArrayLike,
        sigma: Optional[_ArrayLike] = None,
        alpha: Optional[_ArrayLike] = None,
        dt: float = ...,
        deadband: float = ...,
        follow_goal: bool = False,
        theta0: Optional[_ArrayLike] = None,
        theta_min: Optional[_ArrayLike] = None,
        theta_max: Optional[_ArrayLike] = None,
    ) -> "Mrac": ...
    def step(self, q_goal: _ArrayLike, q: _ArrayLike, phi: _ArrayLike) -> Tuple[_F64, str]: ...
    @property
    def theta(self) -> _F64: ...
    @property
    def q_ref(self) -> _F64: ...
    def reset(self) -> None: ...
    @property
    def shape(self) -> Tuple[int, int]: ...

@final
class Rls:
    """Recursive least squares with forgetting and a covariance trace guard."""
    def __new__(
        cls,
        theta0: _ArrayLike,
        forgetting: float = 0.99,
        initial_covariance: float = 1000.0,
        trace_max: float = 1000000.0,
        guard: str = "clamp",
    ) -> "Rls": ...
    def update(self, phi: _ArrayLike, y: float) -> Tuple[float, str]: ...
    @property
    def estimate(self) -> _F64: ...
    @property
    def covariance(self) -> _F64: ...
    def reset_covariance(self) -> None: ...

@final
class Ilc:
    """Paper B's P-type iterative learning control over one wavelength."""
    def __new__(
        cls,
        length: int,
        gain: float = 20.0,
        lead: bool = False,
        q_filter_pole: Optional[float] = None,
        output_min: float = 0.0,
        output_max: float = 10.0,
        u0: float = 0.0,
    ) -> "Ilc": ...
    def step(self, setpoint: float, measurement: float) -> Tuple[float, str]: ...
    def restart(self, u0: float = 0.0) -> None: ...
    @property
    def input(self) -> _F64: ...
    @property
    def iteration(self) -> int: ...
    @property
    def last_iteration_rms(self) -> Optional[float]: ...
    def __len__(self) -> int: ...

@final
class Pso:
    """Paper B's particle swarm optimiser."""
    def __new__(
        cls,
        bounds: _ArrayLike,
        swarm: int = 50,
        iterations: int = 20,
        seed: int = 0,
        variant: str = "paper",
        velocity_clamp: Optional[float] = None,
        initial_velocity: float = 0.0,
    ) -> "Pso": ...
    def minimize(self, f: Union[Callable[[_F64], float], str]) -> Tuple[_F64, float]: ...
    @property
    def size(self) -> Tuple[int, int]: ...

def identify_pam(
    t: _ArrayLike,
    volts: _ArrayLike,
    lengths: _ArrayLike,
    model: str = "single",
    budget: str = "converging",
    seed: int = 0,
    bounds: Tuple[float, float] = ...,
) -> Dict[str, Any]: ...
