"""The safety layer: zero voltage is the safe state, faults latch, limits stop outward motion."""

from __future__ import annotations

import numpy as np
import pytest

from imrac.runtime import Fault, SafetyConfig, SafetyLayer
from imrac.runtime.safety import SAFETY_RANGES
from imrac.trajectories import DEFAULT_RANGE_OF_MOTION


def test_clamp_and_pass_through() -> None:
    s = SafetyLayer(2)
    d = s.check(0.0, [30.0, -1.5], [0.2, 0.3])
    assert d.voltage.tolist() == [12.0, -1.5] and d.faults == Fault.NONE


def test_limit_cuts_outward_push_only() -> None:
    s = SafetyLayer(2)
    hi_hip = DEFAULT_RANGE_OF_MOTION.limits("hip")[1]
    lo_knee = DEFAULT_RANGE_OF_MOTION.limits("knee")[0]
    d = s.check(0.0, [5.0, -5.0], [hi_hip, lo_knee])  # both pushing outward
    assert d.voltage.tolist() == [0.0, 0.0] and d.limited.tolist() == [True, True]
    d = s.check(0.001, [-5.0, 5.0], [hi_hip, lo_knee])  # back inward: allowed
    assert d.voltage.tolist() == [-5.0, 5.0] and d.faults == Fault.NONE


@pytest.mark.parametrize(
    ("cmd", "ang", "fault"),
    [
        ([np.nan, 0.0], [0.0, 0.0], Fault.NON_FINITE),
        ([0.0, 0.0], [np.inf, 0.0], Fault.NON_FINITE),
        ([0.0, 0.0], [3.0, 0.0], Fault.RANGE_OF_MOTION),
    ],
)
def test_faults_latch_zero_until_reset(cmd: list[float], ang: list[float], fault: Fault) -> None:
    s = SafetyLayer(2)
    d = s.check(0.0, cmd, ang)
    assert d.faults & fault and d.voltage.tolist() == [0.0, 0.0] and d.safe_state
    d = s.check(0.001, [5.0, 5.0], [0.1, 0.1])  # healthy again, still latched
    assert d.voltage.tolist() == [0.0, 0.0] and d.faults & fault
    s.reset()
    assert s.check(0.002, [5.0, 5.0], [0.1, 0.1]).voltage.tolist() == [5.0, 5.0]


def test_estop_watchdog_and_overspeed() -> None:
    s = SafetyLayer(2, SafetyConfig(watchdog_s=0.05, max_speed_rad_s=10.0))
    s.check(0.0, [1.0, 1.0], [0.1, 0.1])
    s.estop()
    assert s.check(0.001, [1.0, 1.0], [0.1, 0.1]).faults & Fault.ESTOP
    s.reset()
    s.check(0.0, [1.0, 1.0], [0.1, 0.1])
    assert s.check(0.2, [1.0, 1.0], [0.1, 0.1]).faults & Fault.STALE_MEASUREMENT
    s.reset()
    s.check(0.0, [1.0, 1.0], [0.1, 0.1])
    assert s.check(0.001, [1.0, 1.0], [0.2, 0.1]).faults & Fault.OVERSPEED  # 100 rad/s
    s.reset()
    s.check(0.0, [1.0, 1.0], [0.1, 0.1])
    assert s.check_timeout(0.01).faults == Fault.NONE
    assert s.check_timeout(0.1).faults & Fault.STALE_MEASUREMENT


def test_bad_configuration_refused() -> None:
    with pytest.raises(ValueError, match="v_max"):
        SafetyConfig(v_max=0.0)
    with pytest.raises(ValueError, match="expected 2"):
        SafetyLayer(2).check(0.0, [1.0], [0.0, 0.0])


def test_soft_limit_warns_cuts_outward_then_faults_after_its_time() -> None:
    from imrac.runtime import Warning_

    cfg = SafetyConfig(soft_limit_s=0.1, margin_rad=0.05, watchdog_s=0.5)
    s = SafetyLayer(2, cfg)
    hi_knee = cfg.limits.knee_rad[1]
    q = [0.0, hi_knee + 0.01]  # beyond the soft limit, inside the hard one
    d = s.check(0.0, [1.0, 1.0], q)
    assert d.warnings & Warning_.SOFT_LIMIT and d.faults == Fault.NONE
    assert d.voltage.tolist() == [1.0, 0.0]  # the knee's outward push is cut, not the hip's
    d = s.check(0.001, [1.0, -1.0], q)
    assert d.voltage.tolist() == [1.0, -1.0]  # inward is allowed
    assert s.check(0.09, [0.0, -1.0], q).faults == Fault.NONE
    assert s.check(0.099, [0.0, -1.0], q).faults == Fault.NONE
    d = s.check(0.1011, [0.0, -1.0], q)
    assert d.faults & Fault.RANGE_OF_MOTION and d.voltage.tolist() == [0.0, 0.0]
    kinds = [(e.kind, e.t_s) for e in s.events]
    assert kinds == [("warning", 0.0), ("fault", 0.1011)]  # one warning, not one per period


def test_back_inside_resets_the_soft_limit_timer() -> None:
    cfg = SafetyConfig(soft_limit_s=0.1, watchdog_s=0.5)
    s = SafetyLayer(2, cfg)
    out = [0.0, cfg.limits.knee_rad[1] + 0.01]
    inside = [0.0, cfg.limits.knee_rad[1] - 0.01]
    s.check(0.0, [0, 0], out)
    s.check(0.05, [0, 0], inside)
    s.check(0.06, [0, 0], out)
    assert s.check(0.15, [0, 0], out).faults == Fault.NONE  # 90 ms since re-entering
    assert s.check(0.1601, [0, 0], out).faults & Fault.RANGE_OF_MOTION


def test_hard_limit_is_an_immediate_fault() -> None:
    cfg = SafetyConfig(margin_rad=0.05)
    s = SafetyLayer(2, cfg)
    d = s.check(0.0, [0, 0], [cfg.limits.hip_rad[0] - 0.051, 0.0])
    assert d.faults & Fault.RANGE_OF_MOTION
    assert "hard limit" in s.events[0].cause


def test_slew_rate_limit() -> None:
    s = SafetyLayer(1, SafetyConfig(slew_v_per_s=1000.0))
    # 1 V per ms; the first sample after a reset may rise by one millisecond's worth.
    out = [s.check(k * 1e-3, [10.0], [0.0]).voltage[0] for k in range(5)]
    assert out == pytest.approx([1.0, 2.0, 3.0, 4.0, 5.0])
    assert s.check(6e-3, [-10.0], [0.0]).voltage[0] == pytest.approx(3.0)  # 2 ms: 2 V down


def test_gain_bounds() -> None:
    s = SafetyLayer(2, SafetyConfig(max_gain=100.0))
    assert s.check_gains(0.0, {"K": [99.0, -99.0]}) == Fault.NONE
    assert s.check_gains(0.1, {"K": [1.0, -100.5]}) & Fault.GAIN_BOUND
    assert "-100.5" in s.events[-1].cause
    s.reset()
    assert s.check_gains(0.2, {"Lambda": [np.inf, 1.0]}) & Fault.GAIN_BOUND
    s.reset()
    assert s.check_gains(0.3, {"Lambda": [np.nan, 1.0]}) & Fault.GAIN_BOUND


def test_speed_on_the_sensor_clock_not_the_arrival_clock() -> None:
    # A late period reads two samples 50 µs apart on the host that were taken 6 ms apart:
    # 0.03 rad in 6 ms is 5 rad/s (fine), not 600 rad/s.
    s = SafetyLayer(1, SafetyConfig(max_speed_rad_s=10.0))
    s.check(0.010, [0.0], [0.0], measured_at=0.004)
    assert s.check(0.01005, [0.0], [0.03], measured_at=0.010).faults == Fault.NONE
    # The same motion on the arrival clock would have faulted.
    s2 = SafetyLayer(1, SafetyConfig(max_speed_rad_s=10.0))
    s2.check(0.010, [0.0], [0.0])
    assert s2.check(0.01005, [0.0], [0.03]).faults & Fault.OVERSPEED


def test_timeout_holds_the_last_output_then_faults() -> None:
    s = SafetyLayer(1, SafetyConfig(watchdog_s=0.05, slew_v_per_s=1e5))
    s.check(0.0, [3.0], [0.0])
    assert s.check_timeout(0.03).voltage.tolist() == [3.0]
    d = s.check_timeout(0.0501)
    assert d.faults & Fault.STALE_MEASUREMENT and d.voltage.tolist() == [0.0]
    assert "link timeout" in s.events[-1].cause


@pytest.mark.parametrize("name", sorted(SAFETY_RANGES))
def test_every_setting_has_a_physical_range_and_nothing_outside_is_taken(name: str) -> None:
    from imrac.runtime.safety import SafetyError

    lo, hi, _unit = SAFETY_RANGES[name]
    assert 0 < lo < hi < 1e6  # a range, and no setting reaches "off" (0 or a huge value)
    for ok in (lo, hi):
        assert getattr(SafetyConfig(**{name: ok}), name) == ok
    # 1e308 would switch a link timeout or a speed limit off; 0, negatives, NaN and inf are
    # not limits at all.
    for bad in (lo / 2, hi * 2, 1e308, 0.0, -1.0, float("nan"), float("inf"), float("-inf")):
        with pytest.raises(SafetyError, match=name):
            SafetyConfig(**{name: bad})
    with pytest.raises(SafetyError, match=name):
        SafetyConfig(**{name: "1"})


def test_defaults_sit_inside_their_ranges() -> None:
    cfg = SafetyConfig()
    for name, (lo, hi, _unit) in SAFETY_RANGES.items():
        assert lo <= getattr(cfg, name) <= hi, name
