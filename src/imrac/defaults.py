"""One home for the physical defaults every room shares (imports nothing: any room may use it).

Change the supply here and every signature's default follows: the actuator chain's saturation,
the controllers' output limit, the safety layer, the device adapters and identification.

Examples
--------
>>> from imrac.defaults import SUPPLY_V
>>> from imrac.runtime.safety import SafetyConfig
>>> SafetyConfig().v_max == SUPPLY_V
True
"""

from __future__ import annotations

__all__ = ["MAX_AMPLITUDE", "MAX_SUPPLY_V", "MIN_DESIGN_AMPLITUDE", "SUPPLY_V"]

SUPPLY_V = 12.0
"""The papers' motor supply, V: the H-bridges' full duty, the default saturation everywhere."""

MAX_SUPPLY_V = 48.0
"""The largest supply a controller file or a safety configuration may name, V (a 48 V driver)."""

MAX_AMPLITUDE = 1.5
"""Largest walking amplitude, as a multiple of normal gait's deviation from standing."""

MIN_DESIGN_AMPLITUDE = 0.05
"""Smallest amplitude a controller is designed for (a design at rest has nothing to track)."""
