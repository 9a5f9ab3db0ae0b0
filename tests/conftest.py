"""Shared fixtures: the papers' plants and random stable test systems."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest

from imrac.plants import PRESETS, JointModel

# One design cache for the whole run, shared with the CLI subprocesses the tests start: the
# designed IMRAC of a (models, loop) pair is computed once per run, not once per command,
# and never read from (or written to) the developer's own ~/.cache.
os.environ["IMRAC_CACHE_DIR"] = tempfile.mkdtemp(prefix="imrac-test-cache-")
atexit.register(shutil.rmtree, os.environ["IMRAC_CACHE_DIR"], True)


IN_CI = os.environ.get("CI", "").lower() in ("1", "true", "yes")
"""CI sets ``CI=true`` (``.ci/run``): there a missing service fails the run."""


def thread_policies(pid: int) -> dict[int, int]:
    """The scheduling policy of each thread of process ``pid`` by thread id (``/proc``'s
    ``stat``, field 41; ``os.SCHED_OTHER`` is 0), leaving out threads that end while read."""
    out = {}
    for stat in Path(f"/proc/{pid}/task").glob("*/stat"):
        try:
            out[int(stat.parent.name)] = int(stat.read_text().rpartition(")")[2].split()[38])
        except (OSError, IndexError, ValueError):
            continue
    return out


def require(available: bool, what: str, how: str) -> None:
    """A test needs ``what`` (a service or tool, e.g. PostgreSQL): without it, a clear skip
    on a developer's machine (``-ra`` lists the reason) and a failure in CI, where
    ``scripts/test`` installs and starts everything."""
    if available:
        return
    message = f"{what} is not available: {how}"
    if IN_CI:
        pytest.fail(message + " (CI=true: every service must be there)", pytrace=False)
    pytest.skip(message)


def pytest_runtest_setup(item: pytest.Item) -> None:
    if item.get_closest_marker("browser") is not None:
        found = shutil.which("chromium") is not None or os.path.exists("/usr/bin/chromium")
        require(found, "Chromium", "the browser tests drive Debian's chromium (scripts/test "
                "installs it)")  # fmt: skip


@pytest.fixture(params=sorted(PRESETS))
def preset(request: pytest.FixtureRequest) -> JointModel:
    """Each of the four preset joint models in turn."""
    return PRESETS[request.param]


def random_plants(rng: np.random.Generator, n: int) -> list[JointModel]:
    """Random stable third-order joint models around the presets' scale.

    Poles: one fast real pole (electrical, 20..500 rad/s) and a mechanical pair
    (wn 1..10 rad/s, damping 0.1..1.5), gain chosen from a DC gain of 0.5..10 rad/V.
    """
    out = []
    for _ in range(n):
        pe = rng.uniform(20.0, 500.0)
        wn = rng.uniform(1.0, 10.0)
        z = rng.uniform(0.1, 1.5)
        den = np.polymul([1.0, pe], [1.0, 2 * z * wn, wn * wn]) * 1e-3
        b = rng.uniform(0.5, 10.0) * den[-1]
        out.append(JointModel(b, *den))
    return out
