"""Clinician and patient interface: a FastAPI application over the runtime and the session store
(``imrac serve``)."""

from . import _app, _auth, _live, _models
from ._app import *  # noqa: F403
from ._auth import *  # noqa: F403
from ._live import *  # noqa: F403
from ._models import *  # noqa: F403

__all__ = [*_app.__all__, *_auth.__all__, *_live.__all__, *_models.__all__]
