"""Names the command line offers as choices, importable without numpy (``imrac --help``).

Each is defined here once and re-exported where it belongs
(:data:`imrac.control.CONTROLLER_GAINS`, :data:`imrac.tuning.METHODS`,
:data:`imrac.sim.CRITERIA`, :data:`imrac.identify.IDENTIFY_METHODS`,
:data:`imrac.identify.EXCITATION_SIGNALS`): building the argument parser must not load the
numerics that use them.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Literal

__all__ = [
    "ADAPTIVE",
    "CONTROLLERS",
    "CONTROLLER_GAINS",
    "CRITERIA",
    "EXCITATION_SIGNALS",
    "FAMILY_GAINS",
    "IDENTIFY_METHODS",
    "METHODS",
    "Criterion",
    "Method",
]

# Canonical gain names per controller (the spellings accepted: imrac.control._factory).
CONTROLLER_GAINS: Mapping[str, tuple[str, ...]] = {
    "pd": ("K", "Lambda"),
    "pid": ("Kp", "Ki", "Kd"),
}

# The controllers of a walk or a session, and the adaptive ones among them.
CONTROLLERS: tuple[str, ...] = ("mrac", "imrac-zn", "imrac", "imrac-paper", "pd", "pid")
ADAPTIVE: tuple[str, ...] = ("mrac", "imrac-zn", "imrac", "imrac-paper")

# The gains of each joint-model family's adaptive law (initial gains and adaptation rates
# are named by them): the 2023 PD law u = K(e + Λė), the 2019 PID law.
FAMILY_GAINS: Mapping[str, tuple[str, ...]] = {
    "amiri2023": CONTROLLER_GAINS["pd"],
    "amiri2019": CONTROLLER_GAINS["pid"],
}

Criterion = Literal["itae", "iae", "ise", "itse"]
CRITERIA: tuple[Criterion, ...] = ("itae", "iae", "ise", "itse")

Method = Literal["zn", "relay", "ga", "pso", "de"]
METHODS: tuple[Method, ...] = ("zn", "relay", "ga", "pso", "de")

IDENTIFY_METHODS: tuple[str, ...] = ("oe", "arx", "ga", "pso", "de")
EXCITATION_SIGNALS: tuple[str, ...] = ("prbs", "chirp", "steps")
