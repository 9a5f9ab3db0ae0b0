"""Clinician and patient interface: a FastAPI application over the runtime and the session store
(``imrac serve``)."""

from ._app import DEFAULT_DEVICES, check_devices, create_app, hash_password
from ._live import prefer_cpu

__all__ = ["DEFAULT_DEVICES", "check_devices", "create_app", "hash_password", "prefer_cpu"]
