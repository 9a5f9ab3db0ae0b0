"""``imrac design`` for both joints, and the same objective through a Python loop.

Run: ``.venv/bin/python benchmarks/bench_design.py``

(a) The whole design (PSO search over hip and knee gains with its constraints, walk on the
nonlinear leg and the perturbed linearised joints, the adaptation-rate grid over 78 s on
nominal and perturbed legs) with the package's defaults: wall time, target <= 30 s.
(b) One generation of the search's walk term evaluated two ways on the same candidates,
side by side: the compiled statistics kernel (``leg_tracking_stats``, what the design uses),
``simulate_loop`` per candidate on its compiled path (records every signal), and
``simulate_loop(compiled=False)``: the period loop in Python (the engine's general path),
timed on a tenth of the periods and scaled.  The ratio times the design's evaluation count
estimates the search through a Python loop.
"""

from __future__ import annotations

import time

import numpy as np

from imrac.control import PD, PerJoint
from imrac.experiments import DesignSettings, design_controller
from imrac.plants import LegModel, preset_family, virtual_leg
from imrac.sim import simulate_loop
from imrac.sim._stats import leg_tracking_stats
from imrac.trajectories import gait_reference


def main() -> None:
    for family in ("amiri2023", "amiri2019"):
        run(family)


def run(family: str) -> None:
    models = preset_family(family)
    print(f"--- {family}")
    law = "pd" if family == "amiri2023" else "pid"
    # Warm the JIT caches (a small design; its result is not used).
    design_controller(
        models,
        DesignSettings(particles=8, iterations=4, n_perturbed=1, adapt_duration_s=2.0),
    )  # fmt: skip
    t0 = time.perf_counter()
    res = design_controller(models, DesignSettings(law=law))
    wall = time.perf_counter() - t0
    n_eval = res.figures["evaluations"]
    print(f"(a) design, both joints, defaults: {wall:.1f} s wall ({n_eval} candidates)")

    s = DesignSettings()  # the search's walk term is timed with PD candidates
    ref = gait_reference(duration_s=(s.strides + 1) * s.stride_s, amplitude=s.amplitude).angles_rad
    act, sen = s.chain()
    leg = LegModel(virtual_leg(*preset_family("amiri2023").values()))
    rng = np.random.default_rng(0)
    n = s.particles
    kh, lh = 10 ** rng.uniform(0.5, 1.2, n), 10 ** rng.uniform(-2, -1.3, n)
    kk, lk = 10 ** rng.uniform(0.1, 0.5, n), 10 ** rng.uniform(-2, -1.3, n)
    t0 = time.perf_counter()
    leg_tracking_stats([leg] * n, (PD(kh, lh), PD(kk, lk)), ref, dt=s.dt, actuator=act,
                       sensor=sen, rng=np.random.default_rng(1))  # fmt: skip
    fast = time.perf_counter() - t0
    stepper = leg.discretize(s.dt)
    t0 = time.perf_counter()
    for i in range(n):
        simulate_loop(stepper, PerJoint([PD(kh[i], lh[i]), PD(kk[i], lk[i])]), ref,
                      actuator=act, sensor=sen, rng=np.random.default_rng(1))  # fmt: skip
    rec = time.perf_counter() - t0
    tenth = ref[: ref.shape[0] // 10]
    t0 = time.perf_counter()
    for i in range(n):
        simulate_loop(stepper, PerJoint([PD(kh[i], lh[i]), PD(kk[i], lk[i])]), tenth,
                      actuator=act, sensor=sen, rng=np.random.default_rng(1),
                      compiled=False)  # fmt: skip
    slow = (time.perf_counter() - t0) * ref.shape[0] / tenth.shape[0]
    print(f"(b) one generation ({n} candidates, {ref.shape[0]} periods, nominal leg):")
    print(f"    stats kernel {fast * 1e3:.0f} ms | simulate_loop compiled {rec * 1e3:.0f} ms "
          f"({rec / fast:.1f}x) | Python loop {slow:.1f} s ({slow / fast:.0f}x)")  # fmt: skip
    print(f"    the search's leg-walk term through the Python loop: ~{slow / n * n_eval:.0f} s "
          f"(vs {fast / n * n_eval:.1f} s)")  # fmt: skip


if __name__ == "__main__":
    main()
