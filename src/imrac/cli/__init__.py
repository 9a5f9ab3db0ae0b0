"""The ``imrac`` command line: one module per command group, each importing only
:mod:`imrac.cli._common` (the usage error, the flag types, joint models and controller files
given on the command line, stop signals) and never another command's module.

``_plants`` (plants, step, tune, demo), ``_reproduce``, ``_design``, ``_experiment``,
``_runtime`` (run, virtual-device, relay, sessions, export), ``_identify`` (identify,
excite), ``_campaign``, ``_web`` (serve, user); ``_main`` builds the parser from them and maps
errors to exit statuses: an :class:`~imrac.errors.InputError` to one line and 2, a
:class:`~imrac.errors.DeviceError` to one line and 3.

Building the parser imports no numerics (numpy, scipy, numba, the web stack): each command
imports what it runs, so ``imrac --help`` is immediate and ``imrac relay`` runs where only the
standard library and pyserial are installed (a Raspberry Pi).
"""

from ._common import UsageError
from ._main import EXIT_FAULT, EXIT_USAGE, build_parser, main, run

__all__ = ["EXIT_FAULT", "EXIT_USAGE", "UsageError", "build_parser", "main", "run"]
