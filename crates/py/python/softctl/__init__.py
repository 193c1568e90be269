"""softctl: control of pneumatic soft robots.

Truth models of paper A's Grub and King Louie arm and paper B's CARR ankle robot,
their exact zero-order-hold discretisation, and closed-loop runs. Everything is SI:
pascals, radians, metres, seconds.
"""

from softctl._softctl import (
    Grub,
    KingLouie,
    __version__,
    carr_angles,
    carr_lengths,
    run_default,
    run_grub,
    run_scenario,
    scenarios,
    zoh,
)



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
            raise ValueError(f"scenario: {v} is not a TOML number")
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"scenario: cannot write {type(v).__name__} as TOML")


def _dict_to_toml(d):
    if not isinstance(d, dict):
        raise TypeError("scenario must be a path, a TOML string or a dict")
    return "\n".join(f"{k} = {_toml_value(v)}" for k, v in d.items()) + "\n"


def run(scenario, log=True, overrides=None):
    """Runs a scenario: a path to a file, a shipped scenario's name (``softctl.scenarios()``),
    TOML text, or a dict of the same keys. ``overrides`` is a list of ``"key.path=value"``
    strings, as ``softctl run --set``. Returns a :class:`Run`. A wrong scenario raises
    ``ValueError`` naming the key."""
    import os

    if isinstance(scenario, dict):
        text = _dict_to_toml(scenario)
    elif isinstance(scenario, os.PathLike):
        text = os.fspath(scenario)
    elif isinstance(scenario, str):
        text = scenario
    else:
        raise TypeError("scenario must be a path, a TOML string or a dict")
    return Run(run_scenario(text, log=log, overrides=overrides))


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
    "Run",
    "run",
    "run_default",
    "run_grub",
    "scenarios",
    "zoh",
]
