"""softctl: control of pneumatic soft robots.

Truth models of paper A's Grub and King Louie arm and paper B's CARR ankle robot,
their exact zero-order-hold discretisation, and closed-loop runs. Everything is SI:
pascals, radians, metres, seconds.
"""

import numpy as np

from softctl._softctl import (
    ArgumentTypeError,
    Controller,
    Error,
    FileError,
    Grub,
    InputError,
    Ilc,
    KingLouie,
    Mpc,
    Mrac,
    Pid,
    Pso,
    Rls,
    __version__,
    carr_angles,
    carr_lengths,
    identify_pam,
    read_log_file,
    run_default,
    run_grub,
    run_many_scenarios,
    run_scenario,
    scenarios,
    sweep_points,
    sweep_table,
    zoh,
)
from softctl._softctl import controller as _controller


class Run:
    """A closed-loop run: ``t`` (s), ``channels[topic][field]`` (numpy arrays, one
    value per control tick, SI units named in the field), ``metrics`` (the papers'
    metrics, angles in rad), ``scenario`` (its TOML text), ``log`` (the MCAP path or
    None), ``name``, ``robot`` and ``controller``."""

    def __init__(self, d):
        self.name = d["name"]
        self.robot = d["robot"]
        self.controller = d["controller"]
        self.t = d["t"]
        self.channels = d["channels"]
        self.metrics = d["metrics"]
        self.log = d["log"]
        self.scenario = d["scenario"]

    def __repr__(self):
        return f"Run({self.name!r}, robot={self.robot!r}, controller={self.controller!r}, ticks={len(self.t)})"


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        if v != v or v in (float("inf"), float("-inf")):
            raise InputError(f"scenario: {v} is not a TOML number")
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise ArgumentTypeError(f"scenario: cannot write {type(v).__name__} as TOML")


def _dict_to_toml(d):
    if not isinstance(d, dict):
        raise ArgumentTypeError("scenario must be a path, a TOML string or a dict")
    return "\n".join(f"{k} = {_toml_value(v)}" for k, v in d.items()) + "\n"


def _scenario_text(scenario):
    import os

    if isinstance(scenario, dict):
        return _dict_to_toml(scenario)
    if isinstance(scenario, os.PathLike):
        return os.fspath(scenario)
    if isinstance(scenario, str):
        return scenario
    raise ArgumentTypeError("scenario must be a path, a TOML string or a dict")


def run_many(scenarios, log=True, jobs=None):
    """Runs several scenarios (each as :func:`run` takes it) in parallel in Rust over
    ``jobs`` threads (default: the cores), the GIL released. Returns a list of
    :class:`Run` in the same order."""
    texts = [_scenario_text(s) for s in scenarios]
    return [Run(d) for d in run_many_scenarios(texts, log=log, jobs=jobs)]


def controller(scenario, overrides=None):
    """The scenario's controller alone, built as a run builds it: ``u, status =
    ctrl.step(t, y, reference=None)`` for a plant or robot you drive yourself
    (``reference`` held at the given (nr,) array, or the scenario's own when None);
    ``ctrl.reset()``, ``ctrl.theta``, ``ctrl.dt``, ``ctrl.sizes`` (ny, nu, nr),
    ``ctrl.fields``."""
    return _controller(_scenario_text(scenario), overrides)


class Log:
    """An MCAP log read back: ``channels[topic][field]`` (numpy arrays, one value per
    message), ``t`` (the state topic's times, s), ``messages`` (how many were read) and
    ``damage`` (None, or what stopped the reading of a log cut short)."""

    def __init__(self, d):
        self.channels = {k: {f: v for f, v in fields.items() if f != "t"} for k, fields in d["topics"].items()}
        self.times = {k: fields["t"] for k, fields in d["topics"].items()}
        state = [k for k in self.times if k.endswith("/state")]
        self.t = self.times[state[0]] if state else next(iter(self.times.values()), None)
        self.messages = d["messages"]
        self.damage = d["damage"]

    @property
    def complete(self):
        """Whether the log was read to its end."""
        return self.damage is None

    def __repr__(self):
        return f"Log(topics={list(self.channels)}, messages={self.messages}, complete={self.complete})"


def read_log(path):
    """Reads an MCAP log that softctl wrote (a run's, the CLI's): a :class:`Log`. A log
    cut short (a killed run's ``.mcap.part``) reads up to the damage."""
    import os

    return Log(read_log_file(os.fspath(path)))


def sweep(sweep, jobs=None, executor="local", address=None):
    """Runs a sweep (a file or sweep TOML text, see ``sweeps/README.md``) and returns its
    table: a pandas DataFrame if pandas is installed, else a dict of columns (numpy float
    arrays for the metrics, lists of strings for ``point``'s keys and ``status``).

    ``executor="local"`` runs every point in parallel in Rust (``jobs`` threads, the GIL
    released). ``executor="ray"`` runs each point as a Ray task calling this wheel (each
    task runs the Rust closed loop; no Python in the inner loop), on the cluster at
    ``address`` (``ray.init(address=...)``; ``None`` starts or joins a local one) unless
    Ray is already initialised; install it with ``pip install softctl[ray]``. A point's
    base must be a shipped scenario or a path every worker can read. Both executors give
    the same table, row for row."""
    import os

    text = os.fspath(sweep) if isinstance(sweep, os.PathLike) else sweep
    if executor == "local":
        columns, rows = sweep_table(text, jobs=jobs)
    elif executor == "ray":
        columns, rows = _sweep_ray(text, address)
    else:
        raise InputError(f"executor must be \"local\" or \"ray\", got {executor!r}")
    status = columns.index("status")
    table = {}
    for k, name in enumerate(columns):
        cells = [r[k] for r in rows]
        if name == "point":
            table[name] = np.array([int(c) for c in cells])
        elif k <= status:
            table[name] = cells
        else:
            table[name] = np.array([float(c) if c else np.nan for c in cells])
    try:
        import pandas  # type: ignore[import-untyped,import-not-found,unused-ignore]
    except ImportError:
        return table
    return pandas.DataFrame(table)


def _ray_point(base, overrides):
    """One sweep point in a Ray worker: its status and metrics."""
    import softctl

    try:
        r = softctl.run(base, log=False, overrides=overrides)
    except softctl.Error as e:
        return str(e), None
    return "ok", list(r.metrics.items())


def _sweep_ray(text, address):
    try:
        import ray
    except ImportError as e:
        raise ImportError("executor=\"ray\" needs Ray: pip install softctl[ray]") from e
    keys, points = sweep_points(text)
    if not ray.is_initialized():
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    task = ray.remote(_ray_point)
    results = ray.get([task.remote(base, overrides) for _, base, overrides in points])
    names = []
    for status, metrics in results:
        for name, _ in metrics or []:
            if name not in names:
                names.append(name)
    rows = []
    for i, ((cells, _, _), (status, metrics)) in enumerate(zip(points, results)):
        values = dict(metrics or [])
        row = [str(i), *cells, status]
        for name in names:
            v = values.get(name)
            row.append("" if v is None or v != v else repr(float(v)))
        rows.append(row)
    return ["point", *keys, "status", *names], rows


def run(scenario, log=True, overrides=None):
    """Runs a scenario: a path to a file, a shipped scenario's name (``softctl.scenarios()``),
    TOML text, or a dict of the same keys. ``overrides`` is a list of ``"key.path=value"``
    strings, as ``softctl run --set``. Returns a :class:`Run`. A wrong scenario raises
    ``ValueError`` naming the key."""
    return Run(run_scenario(_scenario_text(scenario), log=log, overrides=overrides))


PA_PER_PSI = 6894.757293168361
"""Pascals per psi (exact)."""

KG_PER_LB = 0.45359237
"""Kilograms per pound (exact)."""

__all__ = [
    "Grub",
    "KingLouie",
    "KG_PER_LB",
    "PA_PER_PSI",
    "__version__",
    "carr_angles",
    "carr_lengths",
    "ArgumentTypeError",
    "Controller",
    "Error",
    "FileError",
    "InputError",
    "Ilc",
    "Log",
    "Mpc",
    "Mrac",
    "Pid",
    "Pso",
    "Rls",
    "Run",
    "controller",
    "identify_pam",
    "read_log",
    "run",
    "run_many",
    "run_default",
    "run_grub",
    "scenarios",
    "sweep",
    "zoh",
]
