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

from ..defaults import MAX_AMPLITUDE
from ..errors import InputError
from ..experiments import CONTROLLERS, JOINTS, GaitExperiment, joint_controllers
from ..plants import (
    PHYSICAL_PARAMETERS,
    ActuatorChain,
    LegModel,
    LegParams,
    SensorChain,
    preset_family,
    scale_leg,
    virtual_leg,
)
from ..sim import TrackingStats, ZOHPlant, leg_tracking_stats, tracking_stats
from ..trajectories import gait_reference

FloatArray = NDArray[np.float64]

__all__ = ["DISTRIBUTIONS", "CampaignError", "CampaignSpec", "run_chunk", "summarise"]

DISTRIBUTIONS: tuple[str, ...] = ("loguniform", "normal")
TARGETS: tuple[str, ...] = ("coefficients", "physical")
COEFFICIENTS: tuple[str, ...] = ("b", "a1", "a2", "a3", "a4")
# The physical parameters perturbed in ``target="physical"`` (see the plants' definition).
PHYSICAL = PHYSICAL_PARAMETERS
METRICS: tuple[str, ...] = ("me", "ae", "rms")


class CampaignError(InputError):
    """Campaign settings that cannot be used."""


MAX_CHUNK = 10_000
"""Most plants simulated together (memory ~ chunk x samples): the default is 500."""
MAX_DELAY_SAMPLES = 1_000
"""Longest sensor delay, control periods (1 s at 1 kHz; the loop has 1)."""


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
        Each perturbed quantity is scaled by a factor within ``[1 - perturb, 1 + perturb]``.
    distribution : {"loguniform", "normal"}
        Log-uniform over that interval, or normal with σ = perturb / 2 truncated to it.
    target : {"coefficients", "physical"}
        ``coefficients``: the coefficients ``b, a1..a4`` of each joint's transfer function,
        each joint simulated on its own (exact ZOH).  ``physical``: the link and motor
        parameters (:data:`PHYSICAL`) of the virtual exoskeleton leg whose linearisation is the
        nominal pair of models (:func:`~imrac.plants.virtual_leg`), simulated through the
        nonlinear coupled leg (RK4) with both joints walking together.
    controllers : tuple of str
    duration_s, dt, stride_s, amplitude : float
        The walk (Schwartz 2008 gait) and the control period.
    chunk : int
        Plants per chunk (one vectorised batch).
    seed : int
    encoder_cpr, noise_std_rad, delay_samples : sensor chain (8-bit PWM and ±12 V always on).
    robust : bool
        The robust MIT rule (the papers' law otherwise).
    design : dict, optional
        The designed IMRAC (a controller file's content) that ``imrac`` and ``pd`` run;
        default: designed for the nominal models in each process (memoised).
    fail_chunks : tuple of int
        Chunks that raise on purpose (to test that a failing chunk is reported and the rest
        goes on).
    """

    family: str = "amiri2023"
    n_plants: int = 1000
    perturb: float = 0.2
    distribution: str = "loguniform"
    target: str = "coefficients"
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
    design: dict[str, Any] | None = None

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
        if self.target not in TARGETS:
            raise CampaignError(f"target must be one of {', '.join(TARGETS)}, got {self.target!r}")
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
        if not (math.isfinite(self.amplitude) and 0.0 <= self.amplitude <= MAX_AMPLITUDE):
            raise CampaignError(
                f"amplitude must be in [0, {MAX_AMPLITUDE:g}], got {self.amplitude!r}"
            )
        if not (isinstance(self.chunk, int) and 1 <= self.chunk <= MAX_CHUNK):
            raise CampaignError(f"chunk must be 1..{MAX_CHUNK:,} plants, got {self.chunk!r}")
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise CampaignError(f"seed must be a non-negative integer, got {self.seed!r}")
        if self.noise_std_rad < 0 or self.delay_samples < 0 or self.encoder_cpr < 0:
            raise CampaignError("noise, delay and encoder resolution must be >= 0")
        if not (math.isfinite(self.noise_std_rad) and self.noise_std_rad <= 1.0):
            raise CampaignError(f"noise_std_rad must be at most 1 rad, got {self.noise_std_rad:g}")
        if self.delay_samples > MAX_DELAY_SAMPLES or self.encoder_cpr > 2**24:
            raise CampaignError(
                f"delay_samples must be at most {MAX_DELAY_SAMPLES} and encoder_cpr at most "
                f"{2**24:,}, got {self.delay_samples} and {self.encoder_cpr}"
            )
        if self.design is not None:
            from ..experiments import ControllerSpec, SpecError

            try:
                ControllerSpec.from_dict(self.design)
            except SpecError as exc:
                raise CampaignError(f"design: {exc}") from None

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


def perturbation_factors(
    spec: CampaignSpec, n: int, rng: np.random.Generator, width: int = 5
) -> FloatArray:
    """Factors (n, width) within ``[1 - perturb, 1 + perturb]`` (default: ``b, a1..a4``)."""
    p = spec.perturb
    if p == 0:
        return np.ones((n, width))
    if spec.distribution == "loguniform":
        return np.exp(rng.uniform(math.log(1 - p), math.log(1 + p), size=(n, width)))
    return np.clip(1.0 + rng.normal(0.0, p / 2, size=(n, width)), 1 - p, 1 + p)


def perturbed_legs(spec: CampaignSpec, factors: FloatArray) -> list[LegParams]:
    """The nominal virtual leg with its :data:`PHYSICAL` parameters scaled by ``factors``.

    Parameters
    ----------
    factors : ndarray (n, len(PHYSICAL))

    Returns
    -------
    list of LegParams
    """
    models = preset_family(spec.family)
    nominal = virtual_leg(models["hip"], models["knee"])
    return [scale_leg(nominal, row) for row in factors]


def _experiment(spec: CampaignSpec) -> GaitExperiment:
    kw: dict[str, Any] = {}
    if spec.robust:
        from ..experiments import robust_options

        kw["options"] = robust_options(spec.family)
    if spec.design is not None:
        from ..experiments import ControllerSpec

        kw["design"] = ControllerSpec.from_dict(spec.design)
    return GaitExperiment(
        family=spec.family, controllers=spec.controllers, dt=spec.dt, stride_s=spec.stride_s,
        amplitude=spec.amplitude, duration_s=spec.duration_s, encoder_cpr=spec.encoder_cpr,
        noise_std_rad=spec.noise_std_rad, delay_samples=spec.delay_samples, **kw,
    )  # fmt: skip


def run_chunk(spec: CampaignSpec, i: int) -> dict[str, FloatArray]:
    """Simulate chunk ``i``: per-plant factors and ME/AE/RMS/diverged per controller and joint.

    Returns
    -------
    dict of ndarray (chunk plants,)
        ``plant``, ``chunk``, the factors (``{joint}_f_{coef}``, or ``f_{part}_{parameter}``
        for physical perturbations), ``{controller}_{joint}_{me|ae|rms}`` (rad,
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
    cfg = _experiment(spec)
    actuator = ActuatorChain()
    sensor = SensorChain(
        counts_per_rev=spec.encoder_cpr or None, noise_std_rad=spec.noise_std_rad,
        delay_samples=spec.delay_samples,
    )  # fmt: skip
    # Children of the chunk's seed, by spawn key: (i, 0) factors, (i, 1, c, j) noise per
    # controller and joint (coefficients) or (i, 1, c) per controller (physical: one leg).
    factor_rng = np.random.default_rng(np.random.SeedSequence(spec.seed, spawn_key=(i, 0)))
    if spec.target == "physical":
        f = perturbation_factors(spec, n, factor_rng, len(PHYSICAL))
        for k, (part, name) in enumerate(PHYSICAL):
            out[f"f_{part}_{name}"] = f[:, k]
        legs = [LegModel(p) for p in perturbed_legs(spec, f)]
        for ci, cname in enumerate(spec.controllers):
            ctrls, _, _ = joint_controllers(cfg, cname)
            rng = np.random.default_rng(np.random.SeedSequence(spec.seed, spawn_key=(i, 1, ci)))
            with np.errstate(over="ignore", invalid="ignore"):
                both = leg_tracking_stats(
                    legs, (ctrls[0], ctrls[1]), ref, dt=spec.dt, actuator=actuator,
                    sensor=sensor, rng=rng,
                )  # fmt: skip
            for j in JOINTS:
                _store(out, f"{cname}_{j}", both[j])
        return out
    batches = {}
    for j in JOINTS:
        m = models[j]
        f = perturbation_factors(spec, n, factor_rng)
        coef = np.array([m.b, m.a1, m.a2, m.a3, m.a4]) * f
        for c, name in enumerate(COEFFICIENTS):
            out[f"{j}_f_{name}"] = f[:, c]
        batches[j] = ZOHPlant(coef, spec.dt)
    for ci, cname in enumerate(spec.controllers):
        ctrls, _, _ = joint_controllers(cfg, cname)
        for ji, j in enumerate(JOINTS):
            rng = np.random.default_rng(np.random.SeedSequence(spec.seed, spawn_key=(i, 1, ci, ji)))
            with np.errstate(over="ignore", invalid="ignore"):
                st = tracking_stats(
                    batches[j], ctrls[ji], ref[:, ji], actuator=actuator, sensor=sensor, rng=rng
                )
            _store(out, f"{cname}_{j}", st)
    return out


def _store(out: dict[str, FloatArray], prefix: str, st: TrackingStats) -> None:
    for metric in METRICS:
        out[f"{prefix}_{metric}"] = np.asarray(st[metric], dtype=float)
    out[f"{prefix}_diverged"] = np.asarray(st["diverged"], dtype=float)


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
