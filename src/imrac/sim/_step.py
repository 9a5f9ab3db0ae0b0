"""Unit-step response of plant + controller batches in either view, as a result object."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray

from ..control._pid import PD, PID, PIDState
from ..metrics._step import StepInfo, step_info
from ..plants._batch import as_plant_batch
from ..plants._chain import ActuatorChain, SensorChain, SensorState
from ..stability._margins import Margins, stability_margins
from ..stability._routh import RouthResult, routh_hurwitz
from ._closed_loop import ClosedLoop, SimulationError, sample_times
from ._lti import poly_add
from ._sampled import ZOHPlant, simulate_loop

if TYPE_CHECKING:  # pragma: no cover
    import pandas

FloatArray = NDArray[np.float64]
View = Literal["continuous", "sampled"]

__all__ = [
    "MAX_PROBED_DELAY",
    "SampledMargins",
    "StepResponse",
    "sampled_loop_margins",
    "sampled_loop_poles",
    "sampled_loop_radius",
    "step_response",
]

# The loop map is a dense (6 + delay)^2 matrix per loop; a second of delay at 1 kHz is
# already far beyond anything a joint loop survives.
MAX_PROBED_DELAY = 1000


@dataclass(frozen=True)
class StepResponse:
    """Unit-step responses of a batch of closed loops.

    Attributes
    ----------
    time : ndarray (K,)
        Sample times in s.
    outputs : ndarray (N, K)
        Joint angle in rad for a 1 rad step.
    inputs : ndarray (N, K) or None
        Voltage applied to the motor (sampled view only; the ideal continuous PD/PID has
        an impulse at t = 0 that no sample can hold).
    stable : ndarray (N,) bool
        Closed-loop stability (continuous poles in view (a); discrete loop poles of the
        linear sampled loop in view (b)).
    poles : ndarray (N, n) complex
        Closed-loop poles: s-plane (rad/s) in view (a), z-plane in view (b).
    final_value : ndarray (N,)
        Steady-state value (closed-loop DC gain), NaN where unstable.
    view : {"continuous", "sampled"}
    labels : tuple of str
    loop_num, loop_den : ndarray (N, .)
        Ideal continuous open loop ``L = C G`` (both views), for margins and Routh-Hurwitz.
    """

    time: FloatArray
    outputs: FloatArray
    inputs: FloatArray | None
    stable: NDArray[np.bool_]
    poles: NDArray[np.complex128]
    final_value: FloatArray
    view: View
    labels: tuple[str, ...]
    loop_num: FloatArray
    loop_den: FloatArray

    @property
    def size(self) -> int:
        """Number of responses in the batch."""
        return int(self.outputs.shape[0])

    def info(self, **kwargs: Any) -> StepInfo:
        """Step metrics (:func:`imrac.metrics.step_info`) with the exact final value."""
        return step_info(
            self.time, self.outputs, final_value=self.final_value, stable=self.stable, **kwargs
        )

    def margins(self) -> Margins:
        """Gain and phase margins of the ideal continuous open loop ``C G``."""
        return stability_margins(self.loop_num, self.loop_den)

    def routh(self, index: int = 0) -> RouthResult:
        """Routh-Hurwitz test of the ideal continuous closed loop ``den(C G) + num(C G)``."""
        return routh_hurwitz(
            poly_add(self.loop_den[index : index + 1], self.loop_num[index : index + 1])[0]
        )

    def to_pandas(self) -> pandas.DataFrame:
        """Long-format table: time_s, response (index), label, angle_rad[, voltage_v]."""
        import pandas as pd

        n, k = self.outputs.shape
        data: dict[str, Any] = {
            "time_s": np.tile(self.time, n),
            "response": np.repeat(np.arange(n), k),
            "label": np.repeat(np.array(self.labels, dtype=object), k),
            "angle_rad": self.outputs.reshape(-1),
        }
        if self.inputs is not None:
            data["voltage_v"] = self.inputs.reshape(-1)
        return pd.DataFrame(data)

    def plot(self, title: str = "") -> Any:
        """A matplotlib figure of the response (:func:`imrac.plotting.step_figure`).

        Imported only when called, as python-control's ``TimeResponseData.plot`` delegates
        to ``timeplot``: the numerics never need matplotlib themselves."""
        from ..plotting import step_figure

        return step_figure([(title, self, list(self.labels))])


def _controller_state_vec(state: PIDState) -> FloatArray:
    return np.stack([state.integral, state.prev_error, state.derivative], axis=-1)


def sampled_loop_poles(
    plant: ZOHPlant, controller: PD | PID, *, delay_samples: int = 0
) -> NDArray[np.complex128]:
    """z-plane poles of the *linear* sampled-data loop (no saturation, no quantisation).

    The loop map ``z_{k+1} = F z_k`` (plant state, controller state, delay line) is read off
    by applying one period of the very same ``controller.step`` and plant step to each unit
    state, which is exact because every stage is linear once the actuator limits are off.

    Returns
    -------
    ndarray (N, 3 + 3 + delay_samples)
    """
    if delay_samples > MAX_PROBED_DELAY:
        raise SimulationError(
            f"delay of {delay_samples} samples is too long to analyse (at most {MAX_PROBED_DELAY})"
        )
    ctrl = dataclasses.replace(controller, u_max=None)
    n = max(plant.size, ctrl.batch_size)
    shape = (n, 1)
    sensor = SensorChain(delay_samples=delay_samples)
    nz = 3 + 3 + delay_samples
    F = np.zeros((n, nz, nz))
    zero_ref = np.zeros(shape)
    for i in range(nz):
        z = np.zeros((n, nz))
        z[:, i] = 1.0
        x = z[:, :3]
        cs = PIDState(z[:, 3:4], z[:, 4:5], z[:, 5:6])
        ss = SensorState(z[:, 6:].T[..., None].copy())
        y, ss2 = sensor.measure(ss, plant.output(x))
        u, cs2 = ctrl.step(cs, zero_ref, y)
        x2 = plant.step(x, np.broadcast_to(u, shape))
        F[:, :3, i] = x2
        F[:, 3:6, i] = _controller_state_vec(cs2)[:, 0, :]
        if delay_samples:
            F[:, 6:, i] = ss2.buffer[:, :, 0].T
    # With Ki = 0 the integral state never reaches the output; its self-loop would add an
    # eigenvalue at z = 1 that says nothing about the loop, so it is cut.
    no_int = np.asarray(ctrl.gains[1]) == 0.0
    F[np.broadcast_to(no_int, (n,)), 3, 3] = 0.0
    eig = np.linalg.eigvals(F).astype(np.complex128)
    order = np.argsort(-np.abs(eig), axis=-1, kind="stable")
    return np.take_along_axis(eig, order, axis=-1)


def sampled_loop_radius(
    plant: ZOHPlant, controller: PD | PID, *, delay_samples: int = 0
) -> FloatArray:
    """Largest closed-loop pole magnitude ``max |z|`` of the linear sampled-data loop.

    The spectral radius of the loop map of :func:`sampled_loop_poles` (no saturation, no
    quantisation): below 1 the sampled loop is stable, above 1 it diverges (or, saturated,
    rings in a limit cycle).

    Parameters
    ----------
    plant : ZOHPlant
        The sampled plants (batch of N, or broadcast against the controller's gains).
    controller : PD or PID
        The discrete controller (batched gains); its ``u_max`` is ignored.
    delay_samples : int, optional
        Measurement delay in samples (default 0).

    Returns
    -------
    ndarray (N,)
        ``max |z|`` of each member's loop.
    """
    zp = sampled_loop_poles(plant, controller, delay_samples=delay_samples)
    return np.asarray(np.max(np.abs(zp), axis=-1), dtype=np.float64)


@dataclass(frozen=True)
class SampledMargins:
    """Gain and phase margins of the linear sampled loop, broken at the plant input.

    Attributes
    ----------
    gain_margin : ndarray (N,)
        Smallest factor on the loop gain that reaches instability (``1/|L|`` where the phase
        of ``L(e^{j w dt})`` crosses -180 deg); ``inf`` if it never crosses below Nyquist.
    phase_margin_deg : ndarray (N,)
        ``180 + angle L`` at the lowest-margin gain crossover (``|L| = 1``); ``inf`` if none.
    crossover_rad_s : ndarray (N,)
        Gain-crossover frequency of that phase margin (NaN if none).
    """

    gain_margin: FloatArray
    phase_margin_deg: FloatArray
    crossover_rad_s: FloatArray

    @property
    def gain_margin_db(self) -> FloatArray:
        """``20 log10`` of :attr:`gain_margin`."""
        with np.errstate(divide="ignore"):
            return np.asarray(20.0 * np.log10(self.gain_margin))


def _open_loop_maps(
    plant: ZOHPlant, controller: PD | PID, delay_samples: int
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(A, B, C)`` of the sampled loop opened at the plant input ``v``: one period of the
    same plant, sensor and ``controller.step`` code, probed on unit states (exact: linear)."""
    ctrl = dataclasses.replace(controller, u_max=None)
    n = max(plant.size, ctrl.batch_size)
    shape = (n, 1)
    sensor = SensorChain(delay_samples=delay_samples)
    nz = 6 + delay_samples
    A = np.zeros((n, nz, nz))
    B = np.zeros((n, nz))
    C = np.zeros((n, nz))
    zero_ref = np.zeros(shape)
    for i in range(nz + 1):
        z = np.zeros((n, nz))
        v = np.zeros(shape)
        if i < nz:
            z[:, i] = 1.0
        else:
            v[:] = 1.0
        x = z[:, :3]
        cs = PIDState(z[:, 3:4], z[:, 4:5], z[:, 5:6])
        ss = SensorState(z[:, 6:].T[..., None].copy())
        y, ss2 = sensor.measure(ss, plant.output(x))
        u, cs2 = ctrl.step(cs, zero_ref, y)
        col = np.zeros((n, nz))
        col[:, :3] = plant.step(x, v)
        col[:, 3:6] = _controller_state_vec(cs2)[:, 0, :]
        if delay_samples:
            col[:, 6:] = ss2.buffer[:, :, 0].T
        if i < nz:
            A[:, :, i] = col
            C[:, i] = np.broadcast_to(u, shape)[:, 0]
        else:
            B[:] = col
    no_int = np.asarray(ctrl.gains[1]) == 0.0
    A[np.broadcast_to(no_int, (n,)), 3, 3] = 0.0
    return A, B, C


def sampled_loop_margins(
    plant: ZOHPlant, controller: PD | PID, *, delay_samples: int = 0, n_freq: int = 4000
) -> SampledMargins:
    """Gain and phase margins of the linear sampled loop (ZOH plant, sensor delay, the
    discrete controller with its derivative filter), from ``L(z) = -C (zI - A)^{-1} B`` on
    a logarithmic grid from ``1e-3 / dt`` to Nyquist; crossings refined linearly.

    Closing the loop of these maps gives exactly :func:`sampled_loop_poles`' loop matrix
    ``A + B C`` (tested), so the margins describe the loop that runs.
    """
    if delay_samples > MAX_PROBED_DELAY:
        raise SimulationError(f"delay of {delay_samples} samples is too long to analyse")
    A, B, C = _open_loop_maps(plant, controller, delay_samples)
    dt = plant.dt
    w = np.geomspace(1e-3 / dt, np.pi / dt * (1 - 1e-9), n_freq)
    z = np.exp(1j * w * dt)
    n, nz, _ = A.shape
    eye = np.eye(nz)
    M = z[None, :, None, None] * eye - A[:, None, :, :]
    X = np.linalg.solve(M, np.broadcast_to(B[:, None, :, None], (n, w.size, nz, 1)))[..., 0]
    L = -np.einsum("nk,nwk->nw", C.astype(complex), X)
    mag = np.abs(L)
    ph = np.unwrap(np.angle(L), axis=1)
    gm = np.full(n, np.inf)
    pm = np.full(n, np.inf)
    wc = np.full(n, np.nan)
    for i in range(n):
        # Phase crossings of -180 deg (mod 360): where (phase + 180) / 360 crosses an integer.
        k = (ph[i] + np.pi) / (2 * np.pi)
        fl = np.floor(k)
        idx = np.nonzero(fl[1:] != fl[:-1])[0]
        for j in idx:
            level = max(fl[j], fl[j + 1])
            t = (level - k[j]) / (k[j + 1] - k[j])
            m = mag[i, j] + t * (mag[i, j + 1] - mag[i, j])
            if m > 0:
                gm[i] = min(gm[i], 1.0 / m)
        lm = np.log(np.maximum(mag[i], 1e-300))
        idx = np.nonzero(np.sign(lm[1:]) != np.sign(lm[:-1]))[0]
        for j in idx:
            t = -lm[j] / (lm[j + 1] - lm[j])
            p = ph[i, j] + t * (ph[i, j + 1] - ph[i, j])
            margin = np.degrees((p + np.pi) % (2 * np.pi))
            margin = margin - 360.0 if margin > 180.0 else margin
            if margin < pm[i]:
                pm[i] = margin
                wc[i] = w[j] + t * (w[j + 1] - w[j])
    return SampledMargins(gm, pm, wc)


def step_response(
    plant: object,
    controller: PD | PID,
    *,
    t_end: float = 10.0,
    dt: float = 1e-3,
    view: View = "continuous",
    actuator: ActuatorChain | None = None,
    sensor: SensorChain | None = None,
    rng: np.random.Generator | None = None,
) -> StepResponse:
    """Unit-step response of plant(s) under controller(s), batched.

    Parameters
    ----------
    plant : plant or batch
        A :class:`~imrac.plants.JointModel`, preset name, ``control.TransferFunction``,
        list of them, or a :class:`~imrac.plants.PlantBatch`.
    controller : PD or PID
        Gains may be batches; plants and gains broadcast against each other.
    t_end, dt : float
        Horizon and sample period in s.
    view : {"continuous", "sampled"}
        ``"continuous"`` (default): the ideal loop ``C G / (1 + C G)`` of the papers, exact
        at the sample times.  ``"sampled"``: ZOH plant, discrete controller (``controller.dt``
        is replaced by ``dt``), actuator and sensor chains.
    actuator, sensor : chains, optional
        Sampled view only; default 12 V saturation + 8-bit PWM, ideal sensor.  The
        controller's anti-windup limit is set to the actuator's ``v_max``.
    rng : numpy.random.Generator, optional
        Needed when the sensor adds noise.

    Returns
    -------
    StepResponse

    Examples
    --------
    >>> from imrac.control import PD
    >>> r = step_response("amiri2023:hip", PD(1.6017, 2.1741))
    >>> bool(r.stable[0]), round(float(r.final_value[0]), 4)
    (True, 0.9009)
    """
    times = sample_times(t_end, dt)
    batch = as_plant_batch(plant)
    if view == "continuous":
        if actuator is not None or sensor is not None:
            raise SimulationError("actuator and sensor chains belong to the sampled view")
        loop = ClosedLoop(batch, controller)
        y = loop.step_outputs(times)
        return StepResponse(
            time=times,
            outputs=y,
            inputs=None,
            stable=loop.stable,
            poles=loop.poles,
            final_value=loop.dc_gain,
            view="continuous",
            labels=loop.plants.names,
            loop_num=loop.loop_num,
            loop_den=loop.loop_den,
        )
    if view != "sampled":
        raise SimulationError(f"unknown view {view!r}; use 'continuous' or 'sampled'")
    n = max(batch.size, controller.batch_size)
    batch = batch.broadcast_to(n)
    act = actuator if actuator is not None else ActuatorChain()
    # The anti-windup limit is the actuator's limit: integrating while the motor cannot
    # follow is what it exists to prevent, and holding the integral when nothing saturates
    # would distort the loop.
    ctrl = dataclasses.replace(controller, dt=dt, u_max=act.v_max)
    zplant = ZOHPlant(batch, dt)
    sen = sensor if sensor is not None else SensorChain()
    zp = sampled_loop_poles(zplant, ctrl, delay_samples=sen.delay_samples)
    stable = np.all(np.abs(zp) < 1.0, axis=-1)
    with np.errstate(over="ignore", invalid="ignore"):  # diverging members may overflow
        record = simulate_loop(
            zplant, ctrl, np.ones(times.size), batch=n, actuator=act, sensor=sen, rng=rng
        )
    loop = ClosedLoop(batch, controller)
    # The linear sampled loop settles where the continuous one does (same static gain: the
    # hold and the discrete filters are exact at DC).  Metrics are measured against that
    # equilibrium, so limits and quantisation show up as error instead of being absorbed
    # into a "final value" read off an unsettled last sample.
    final = np.where(stable, loop.static_gain, np.nan)
    return StepResponse(
        time=times,
        outputs=record.angle[:, :, 0].T.copy(),
        inputs=record.voltage[:, :, 0].T.copy(),
        stable=stable,
        poles=zp,
        final_value=final,
        view="sampled",
        labels=batch.names,
        loop_num=loop.loop_num,
        loop_den=loop.loop_den,
    )
