"""The curated namespaces: every name a package's ``__all__`` promises is there."""

from __future__ import annotations

import importlib
import pkgutil

import pytest

import imrac

SUBPACKAGES = sorted(f"imrac.{m.name}" for m in pkgutil.iter_modules(imrac.__path__) if m.ispkg)
PACKAGES = ["imrac", *SUBPACKAGES]


@pytest.mark.parametrize("name", PACKAGES)
def test_every_exported_name_exists(name: str) -> None:
    mod = importlib.import_module(name)
    exported = getattr(mod, "__all__", None)
    assert exported, f"{name} has no __all__"
    missing = [n for n in exported if not hasattr(mod, n)]
    assert not missing, f"{name}.__all__ lists missing names: {missing}"


def test_star_import_of_the_top_level() -> None:
    ns: dict[str, object] = {}
    exec("from imrac import *", ns)
    for n in ("PID", "PD", "make_controller", "JointModel", "step_response", "step_costs"):
        assert n in ns
