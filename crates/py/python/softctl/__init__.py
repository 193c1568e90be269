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
    zoh,
)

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
    "run_default",
    "run_grub",
    "zoh",
]
