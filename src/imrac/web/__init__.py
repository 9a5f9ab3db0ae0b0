"""Clinician and patient interface: a FastAPI application over the runtime and the session store
(``imrac serve``)."""

from ._app import create_app, hash_password

__all__ = ["create_app", "hash_password"]
