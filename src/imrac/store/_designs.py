"""The on-disk cache of IMRAC designs.

``--controller imrac`` with no controller file, and the clinic's sessions, use the design for
the models and the loop in use: computed once and kept under ``$IMRAC_CACHE_DIR/designs``
(default ``$XDG_CACHE_HOME/imrac/designs``, else ``~/.cache/imrac/designs``), keyed by the
models, the design settings and the imrac version.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from .._outputs import atomic_write_text

if TYPE_CHECKING:
    from ..experiments import ControllerSpec, DesignSettings
    from ..plants import JointModel

__all__ = ["cached_design", "design_cache_dir"]


def design_cache_dir() -> Path:
    """Where designs are cached (``$IMRAC_CACHE_DIR/designs``, ``$XDG_CACHE_HOME/imrac/designs``
    or ``~/.cache/imrac/designs``)."""
    env = os.environ.get("IMRAC_CACHE_DIR")
    if env:
        return Path(env) / "designs"
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "imrac" / "designs"


def cached_design(
    models: dict[str, JointModel], settings: DesignSettings,
    progress: Callable[[str], None] | None = None,
) -> ControllerSpec:  # fmt: skip
    """The design for ``models`` and ``settings``: from the cache, or computed and stored
    (an unwritable cache only costs the time of designing again).

    ``progress`` is told when a design has to be computed (it takes seconds to minutes)."""
    from .. import __version__
    from ..experiments import ControllerSpec, SpecError, design_controller, models_digest

    key = hashlib.sha256(
        f"{models_digest(models)}|{settings!r}|{__version__}".encode()
    ).hexdigest()[:24]
    path = design_cache_dir() / f"{key}.json"
    try:
        spec = ControllerSpec.from_json(path.read_text(encoding="utf-8"))
        spec.check_models(models)
        return spec
    except (OSError, UnicodeDecodeError, SpecError):
        pass
    if progress is not None:
        progress(f"designing IMRAC for models {models_digest(models)} at "
                 f"{settings.rate_hz:g} Hz (first use; cached for next time)")  # fmt: skip
    spec = design_controller(models, settings, version=__version__).spec
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, spec.to_json())
    except OSError:
        pass
    return spec
