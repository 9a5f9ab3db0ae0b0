"""Robustness campaigns, the numerics: perturbed plants, one chunk, the summary (no I/O).

Chunk ``i`` of a campaign with seed ``s`` draws everything from
``SeedSequence(s, spawn_key=(i, ...))`` — exactly the children ``SeedSequence(s).spawn`` gives —
so a chunk's result depends only on the settings and its index, whichever process, machine or
executor runs it.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..experiments._gait import CONTROLLERS, JOINTS, GaitExperiment, joint_controllers
from ..plants._chain import ActuatorChain, SensorChain
from ..plants._joint import preset_family
from ..sim._sampled import ZOHPlant
from ..sim._stats import tracking_stats
from ..trajectories import gait_reference

FloatArray = NDArray[np.float64]

__all__ = [
    "DISTRIBUTIONS",
    "CampaignError",
    "CampaignSpec",
    "chunk_seed",
    "perturbation_factors",
    "run_chunk",
    "summarise",
]

DISTRIBUTIONS: tuple[str, ...] = ("loguniform", "normal")
METRICS: tuple[str, ...] = ("me", "ae", "rms")


class CampaignError(ValueError):
    """Campaign settings that cannot be used."""


@dataclass(frozen=True)
class CampaignSpec:
    """What a campaign simulates.

    Parameters
    ----------
    family : str
        Nominal joint models and adaptive law (``amiri2023`` / ``amiri2019``); every controller
        is designed on the nominal models and run on each perturbed plant.
    n_plants : int
        Perturbed (hip, knee) plant pairs.
    perturb : float
        Each coefficient ``b, a1..a4`` is scaled by a factor within ``[1 - perturb, 1 + perturb]``.
    distribution : {"loguniform", "normal"}
        Log-uniform over that interval, or normal with σ = perturb / 2 truncated to it.
    controllers : tuple of str
    duration_s, dt, stride_s, amplitude : float
        The walk (Schwartz 2008 gait) and the control period.
    chunk : int
        Plants per chunk (one vectorised batch).
    seed : int
    encoder_cpr, noise_std_rad, delay_samples : sensor chain (8-bit PWM and ±12 V always on).
    robust : bool
        The robust MIT rule (the papers' law otherwise).
    fail_chunks : tuple of int
        Chunks that raise on purpose (to test that a failing chunk is reported and the rest
        goes on).
    """

    family: str = "amiri2023"
    n_plants: int = 1000
    perturb: float = 0.2
    distribution: str = "loguniform"
    controllers: tuple[str, ...] = ("mrac", "imrac-zn", "imrac")
    duration_s: float = 78.0
    dt: float = 1e-3
    stride_s: float = 2.5
    amplitude: float = 1.0
    chunk: int = 500
    seed: int = 0
    encoder_cpr: int = 8192
    noise_std_rad: float = 2e-4
    delay_samples: int = 1
    robust: bool = False
    fail_chunks: tuple[int, ...] = field(default=())

    def __post_init__(self) -> None:
        if self.family not in ("amiri2023", "amiri2019"):
            raise CampaignError(f"unknown plant family {self.family!r} (amiri2023|amiri2019)")
        if not (isinstance(self.n_plants, int) and 1 <= self.n_plants <= 10_000_000):
            raise CampaignError(f"n_plants must be 1..10,000,000, got {self.n_plants!r}")
        if not (math.isfinite(self.perturb) and 0.0 <= self.perturb < 1.0):
            raise CampaignError(f"perturb must be in [0, 1), got {self.perturb!r}")
        if self.distribution not in DISTRIBUTIONS:
            raise CampaignError(
                f"distribution must be one of {', '.join(DISTRIBUTIONS)}, got {self.distribution!r}"
            )
        if not self.controllers:
            raise CampaignError("no controller given")
        for c in self.controllers:
            if c not in CONTROLLERS:
                raise CampaignError(f"unknown controller {c!r}; known: {', '.join(CONTROLLERS)}")
        if len(set(self.controllers)) != len(self.controllers):
            raise CampaignError("a controller is listed twice")
        for name in ("duration_s", "dt", "stride_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise CampaignError(f"{name} must be positive, got {v!r}")
        if self.duration_s / self.dt > 10_000_000:
            raise CampaignError("duration / dt beyond 10 million periods")
        if not (math.isfinite(self.amplitude) and 0.0 <= self.amplitude <= 1.5):
            raise CampaignError(f"amplitude must be in [0, 1.5], got {self.amplitude!r}")
        if not (isinstance(self.chunk, int) and self.chunk >= 1):
            raise CampaignError(f"chunk must be a positive integer, got {self.chunk!r}")
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise CampaignError(f"seed must be a non-negative integer, got {self.seed!r}")
        if self.noise_std_rad < 0 or self.delay_samples < 0 or self.encoder_cpr < 0:
            raise CampaignError("noise, delay and encoder resolution must be >= 0")

    @property
    def n_chunks(self) -> int:
        """Number of chunks."""
        return -(-self.n_plants // self.chunk)

    def chunk_range(self, i: int) -> tuple[int, int]:
        """Global plant indices ``[start, stop)`` of chunk ``i``."""
        start = i * self.chunk
        return start, min(self.n_plants, start + self.chunk)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready settings."""
        d = asdict(self)
        d["controllers"] = list(self.controllers)
        d["fail_chunks"] = list(self.fail_chunks)
        return d


def chunk_seed(spec: CampaignSpec, i: int) -> np.random.SeedSequence:
    """Chunk ``i``'s seed: ``SeedSequence(seed).spawn(n_chunks)[i]``, built directly."""
    return np.random.SeedSequence(spec.seed, spawn_key=(i,))


def perturbation_factors(spec: CampaignSpec, n: int, rng: np.random.Generator) -> FloatArray:
    """Factors (n, 5) on ``b, a1, a2, a3, a4`` within ``[1 - perturb, 1 + perturb]``."""
    p = spec.perturb
    if p == 0:
        return np.ones((n, 5))
    if spec.distribution == "loguniform":
        return np.exp(rng.uniform(math.log(1 - p), math.log(1 + p), size=(n, 5)))
    return np.clip(1.0 + rng.normal(0.0, p / 2, size=(n, 5)), 1 - p, 1 + p)


def _experiment(spec: CampaignSpec) -> GaitExperiment:
    kw: dict[str, Any] = {}
    if spec.robust:
        from ..adaptive import AdaptiveOptions
        from ..tuning import default_bounds

        box = default_bounds("pd" if spec.family == "amiri2023" else "pid")
        kw["options"] = AdaptiveOptions.robust(box.lower, box.upper)
    return GaitExperiment(
        family=spec.family, controllers=spec.controllers, dt=spec.dt, stride_s=spec.stride_s,
        amplitude=spec.amplitude, duration_s=spec.duration_s, **kw,
    )  # fmt: skip


def run_chunk(spec: CampaignSpec, i: int) -> dict[str, FloatArray]:
    """Simulate chunk ``i``: per-plant factors and ME/AE/RMS/diverged per controller and joint.

    Returns
    -------
    dict of ndarray (chunk plants,)
        ``plant``, ``chunk``, ``{joint}_f_{coef}``, ``{controller}_{joint}_{me|ae|rms}`` (rad,
        NaN where diverged) and ``{controller}_{joint}_diverged`` (0/1).
    """
    if not 0 <= i < spec.n_chunks:
        raise CampaignError(f"chunk {i} out of range (0..{spec.n_chunks - 1})")
    if i in spec.fail_chunks:
        raise RuntimeError(f"chunk {i} fails on purpose (fail_chunks)")
    start, stop = spec.chunk_range(i)
    n = stop - start
    models = preset_family(spec.family)
    ref = gait_reference(
        stride_s=spec.stride_s, amplitude=spec.amplitude, duration_s=spec.duration_s, dt=spec.dt
    ).angles_rad
    out: dict[str, FloatArray] = {
        "plant": np.arange(start, stop, dtype=float),
        "chunk": np.full(n, float(i)),
    }
    batches = {}
    # Children of the chunk's seed, by spawn key: (i, 0) factors, (i, 1, c, j) noise.
    factor_rng = np.random.default_rng(np.random.SeedSequence(spec.seed, spawn_key=(i, 0)))
    for j in JOINTS:
        m = models[j]
        f = perturbation_factors(spec, n, factor_rng)
        coef = np.array([m.b, m.a1, m.a2, m.a3, m.a4]) * f
        for c, name in enumerate(("b", "a1", "a2", "a3", "a4")):
            out[f"{j}_f_{name}"] = f[:, c]
        batches[j] = ZOHPlant(coef, spec.dt)
    cfg = _experiment(spec)
    actuator = ActuatorChain()
    sensor = SensorChain(
        counts_per_rev=spec.encoder_cpr or None, noise_std_rad=spec.noise_std_rad,
        delay_samples=spec.delay_samples,
    )  # fmt: skip
    for ci, name in enumerate(spec.controllers):
        ctrls, _, _ = joint_controllers(cfg, name)
        for ji, j in enumerate(JOINTS):
            rng = np.random.default_rng(np.random.SeedSequence(spec.seed, spawn_key=(i, 1, ci, ji)))
            with np.errstate(over="ignore", invalid="ignore"):
                st = tracking_stats(
                    batches[j], ctrls[ji], ref[:, ji], actuator=actuator, sensor=sensor, rng=rng
                )
            for metric in METRICS:
                out[f"{name}_{j}_{metric}"] = np.asarray(st[metric], dtype=float)
            out[f"{name}_{j}_diverged"] = np.asarray(st["diverged"], dtype=float)
    return out


def summarise(spec: CampaignSpec, table: dict[str, FloatArray]) -> dict[str, Any]:
    """Distributions, percentiles, failure rates and the share of plants on which IMRAC
    beats MRAC, from the concatenated per-plant columns."""
    n = int(table["plant"].size) if "plant" in table else 0
    summary: dict[str, Any] = {}
    for c in spec.controllers:
        summary[c] = {}
        for j in JOINTS:
            rms = table.get(f"{c}_{j}_rms", np.zeros(0))
            me = table.get(f"{c}_{j}_me", np.zeros(0))
            div = table.get(f"{c}_{j}_diverged", np.zeros(0)).astype(bool)
            ok = rms[~div & np.isfinite(rms)]
            ok_me = me[~div & np.isfinite(me)]

            def pct(a: FloatArray, q: float) -> float | None:
                return float(np.percentile(a, q)) if a.size else None

            summary[c][j] = {
                "rms_p5": pct(ok, 5),
                "rms_p50": pct(ok, 50),
                "rms_p95": pct(ok, 95),
                "rms_mean": float(np.mean(ok)) if ok.size else None,
                "me_p50": pct(ok_me, 50),
                "me_p95": pct(ok_me, 95),
                "diverged": float(np.mean(div)) if div.size else None,
                "n": int(div.size),
            }
    beats: dict[str, float | None] = {}
    if "imrac" in spec.controllers and "mrac" in spec.controllers:
        empty = np.zeros(0)
        for j in JOINTS:
            ri, rm = table.get(f"imrac_{j}_rms", empty), table.get(f"mrac_{j}_rms", empty)
            di = table.get(f"imrac_{j}_diverged", empty).astype(bool)
            dm = table.get(f"mrac_{j}_diverged", empty).astype(bool)
            win = ~di & (dm | (ri < rm))
            beats[j] = float(np.mean(win)) if n else None
    return {"n_plants": n, "summary": summary, "share_imrac_beats_mrac": beats}
