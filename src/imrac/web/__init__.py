"""Clinician and patient interface: a FastAPI application over the runtime and the session store
(``imrac serve``)."""

from ._app import DEFAULT_DEVICES, check_devices, create_app, hash_password
from ._live import prefer_cpu
from ._models import LoginAttempt, Patient, User, WebSession

__all__ = [
    "DEFAULT_DEVICES", "LoginAttempt", "Patient", "User", "WebSession", "check_devices",
    "create_app", "hash_password", "prefer_cpu",
]  # fmt: skip
