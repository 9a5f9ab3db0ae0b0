"""One home for imrac's errors: every error the package raises on purpose derives from
:class:`ImracError`.

Two branches, by what the caller should do:

* :class:`InputError` (also a :class:`ValueError`): a value, a setting, a file or a flag that
  cannot be used.  Raised where the value is constructed, before any computation, file or
  motor command; the CLI shows its message as one line and exits 2.
* :class:`DeviceError`: the exoskeleton, its link or its emulator failed.  During motion the
  runtime has already put the motors at zero and recorded the fault; the CLI reports it and
  exits 3.

Each room keeps its own subclass (``PlantError``, ``SpecError``, ``LinkError`` …) where its
values are made, so ``except PlantError`` still reads naturally; ``except ImracError`` catches
them all.  This module imports nothing: every room may import it.

Examples
--------
>>> from imrac.errors import ImracError, InputError
>>> from imrac.plants import PlantError
>>> issubclass(PlantError, InputError) and issubclass(PlantError, ValueError)
True
"""

from __future__ import annotations

__all__ = ["DeviceError", "ImracError", "InputError"]


class ImracError(Exception):
    """Base of every error imrac raises on purpose."""


class InputError(ImracError, ValueError):
    """A value, setting, file or flag that cannot be used (one line; CLI exit status 2)."""


class DeviceError(ImracError):
    """The device, its link or its emulator failed (motors at zero; CLI exit status 3)."""
