"""A recorded session as the clinic shows it: how it ended, how long it ran, and its tracking
figures only when there are enough samples for them to mean something.

The live view's end-of-session summary, the history table and ``/api/sessions/{id}/summary``
are all built here, from the store's session row, so they never disagree.
"""

from __future__ import annotations

import math
from typing import Any

from ..store import session_outcome

__all__ = ["MIN_METRIC_STRIDES", "PLAIN_OUTCOME", "summarize"]

JOINTS = ("left_hip", "left_knee", "right_hip", "right_knee")
MIN_METRIC_STRIDES = 1.0
"""Tracking figures need at least one whole stride: the RMS of a walk over part of a stride
depends on which part (2 samples of a faulted start gave "RMS 0.00")."""

PLAIN_OUTCOME = {
    "completed": "Session completed",
    "stopped": "Stopped before the end",
    "estop": "Stopped with the emergency stop",
    "fault": "Stopped for safety: the motors were switched off",
    "unfinished": "Interrupted before the end",
    "error": "The session did not start",
}
"""What a patient reads about a session's end (never the raw fault text)."""


def _finite(x: Any) -> float | None:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def summarize(row: dict[str, Any], *, for_patient: bool = False) -> dict[str, Any]:
    """The summary of one session from its store row (:func:`imrac.store.list_sessions`).

    ``tracking`` (rad, as recorded) and ``rms_deg`` (per joint, for the page) are None when the
    session ran for less than :data:`MIN_METRIC_STRIDES` strides, with ``metrics_note`` saying
    why.  For a patient the fault causes are replaced by :data:`PLAIN_OUTCOME` words.
    """
    rep = row.get("report") or {}
    settings = row.get("settings") or {}
    faults = list(rep.get("faults") or [])
    outcome = row.get("outcome") or session_outcome(row.get("final_state"), faults)
    rate = _finite(row.get("rate_hz")) or 1000.0
    n = int(row.get("samples") or 0)
    duration = _finite(rep.get("duration_s"))
    if duration is None:
        duration = n / rate
    stride = _finite(settings.get("stride_s"))
    strides = int(duration // stride) if stride else None
    tracking = rep.get("tracking")
    note = None
    enough = stride is not None and duration >= MIN_METRIC_STRIDES * stride
    if not enough or not isinstance(tracking, dict):
        tracking = None
        note = (
            f"too short for tracking figures ({duration:.2f} s; at least one stride of "
            f"{stride:g} s)" if stride else "no tracking figures: unknown stride"
        )  # fmt: skip
    rms_deg = None
    if tracking is not None:
        joints = tracking.get("joints") or {}
        rms_deg = {j: _deg(joints.get(j, {}).get("rms")) for j in JOINTS}
    out: dict[str, Any] = {
        "id": row["id"], "patient_id": row.get("patient_id"), "controller": row.get("controller"),
        "started_at": row.get("started_at"), "final_state": row.get("final_state"),
        "outcome": outcome, "status": PLAIN_OUTCOME[outcome], "duration_s": round(duration, 3),
        "strides": strides, "samples": n, "tracking": tracking, "rms_deg": rms_deg,
        "metrics_note": note,
    }  # fmt: skip
    if for_patient:
        out["faults"] = [{"t_s": f.get("t_s"), "cause": PLAIN_OUTCOME[outcome]} for f in faults][:1]
    else:
        out["faults"] = faults
    return out


def _deg(rad: Any) -> float | None:
    v = _finite(rad)
    return None if v is None else round(math.degrees(v), 3)
