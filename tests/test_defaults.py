"""One home for the physical defaults (issue 17): every signature's supply default, the
safety layer's and the controller file's upper bounds, and the walking amplitude limit are
``imrac.defaults``'s, not literals of their own."""

from __future__ import annotations

import inspect

import pytest

from imrac import defaults


def _default(fn: object, name: str) -> object:
    return inspect.signature(fn).parameters[name].default  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("where", "param"),
    [
        ("imrac.plants:voltage_to_pwm", "v_max"),
        ("imrac.plants:pwm_to_voltage", "v_max"),
        ("imrac.plants:ActuatorChain", "v_max"),
        ("imrac.control:PD", "u_max"),
        ("imrac.control:PID", "u_max"),
        ("imrac.adaptive:MITPD2023", "u_max"),
        ("imrac.runtime.safety:SafetyConfig", "v_max"),
        ("imrac.experiments:ControllerSpec", "v_max"),
        ("imrac.experiments:DesignSettings", "v_max"),
        ("imrac.hw.firmware_model:FirmwareModel", "v_max"),
        ("imrac.identify:read_identification_csv", "v_max"),
        ("imrac.identify:parse_identification_csv", "v_max"),
        ("imrac.identify:IdentificationData", "v_max"),
    ],
)
def test_every_supply_default_is_the_one_home(where: str, param: str) -> None:
    import importlib

    module, _, name = where.partition(":")
    obj = getattr(importlib.import_module(module), name)
    assert _default(obj, param) == defaults.SUPPLY_V == 12.0


def test_the_limits_come_from_the_one_home() -> None:
    from imrac.experiments._spec import MAX_V
    from imrac.runtime.safety import SAFETY_RANGES
    from imrac.trajectories import MAX_AMPLITUDE

    assert SAFETY_RANGES["v_max"][1] == MAX_V == defaults.MAX_SUPPLY_V
    assert MAX_AMPLITUDE == defaults.MAX_AMPLITUDE == 1.5
