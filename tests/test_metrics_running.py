"""Constant-memory statistics of the real-time loop against numpy's batch results."""

from __future__ import annotations

import numpy as np
import pytest

from imrac.metrics import RunningPercentiles, RunningTracking, tracking_metrics


def test_running_tracking_equals_the_batch_statistics() -> None:
    rng = np.random.default_rng(7)
    e = rng.normal(0.0, 0.02, size=(5000, 4)) + np.array([0.0, 0.01, -0.003, 0.5])
    acc = RunningTracking(4)
    for row in e:
        acc.update(row)
    got = acc.metrics()
    ref = tracking_metrics(e.T)
    for name in ("me", "ae", "rms"):
        np.testing.assert_allclose(getattr(got, name), getattr(ref, name), rtol=1e-12)
    pooled = acc.metrics([0, 2])  # the hip of both legs, as the run report pools them
    ref_hip = tracking_metrics(e[:, [0, 2]].reshape(-1))
    for name in ("me", "ae", "rms"):
        assert float(getattr(pooled, name)) == pytest.approx(float(getattr(ref_hip, name)),
                                                             rel=1e-12)  # fmt: skip


def test_a_non_finite_sample_makes_the_signal_unstable() -> None:
    acc = RunningTracking(2)
    acc.update([0.1, 0.2])
    acc.update([float("nan"), 0.1])
    m = acc.metrics()
    assert np.isnan(m.rms[0]) and not m.stable[0] and m.stable[1]
    assert np.isnan(float(acc.metrics([0, 1]).rms))
    with pytest.raises(ValueError, match="no sample"):
        RunningTracking(1).metrics()


def test_running_percentiles_within_one_bin_of_numpy() -> None:
    rng = np.random.default_rng(3)
    x = np.concatenate([rng.exponential(40.0, 20_000), [250_000.0]])  # one beyond the range
    h = RunningPercentiles(resolution=1.0, limit=100_000.0)
    for v in x:
        h.add(float(v))
    assert h.n == x.size and h.max == x.max()
    for q in (1, 50, 90, 99, 99.9):
        exact = float(np.percentile(x, q, method="inverted_cdf"))
        assert exact <= h.percentile(q) <= exact + 1.0, q
    assert h.percentile(100) == 250_000.0
    assert np.isnan(RunningPercentiles().percentile(50))
    with pytest.raises(ValueError):
        h.add(-1.0)
    with pytest.raises(ValueError):
        h.add(float("nan"))
