"""What every ``imrac`` sub-command shares: the one usage error, the flag types (one
converter for numeric flags), joint models given on the command line, controller files and
the design cache, and the stop signals of a running loop.

The command modules (``_plants``, ``_experiment``, ``_runtime``, ...) import this module and
never one another.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Any

from .._choices import FAMILY_GAINS
from ..errors import InputError

if TYPE_CHECKING:
    from ..experiments import ControllerSpec, GaitExperiment
    from ..plants import JointModel

__all__ = [
    "EXIT_FAULT", "EXIT_USAGE", "MAX_FILE_BYTES", "UsageError", "design_progress",
    "existing_db", "int_arg", "joint_gains", "joint_model_args", "load_controller_file",
    "load_model_file", "number_arg", "parse_plant", "read_small_text", "record_id", "seed_arg",
    "shown", "stop_signals", "with_design",
]  # fmt: skip


EXIT_USAGE = 2
"""Bad input: one line on stderr naming what is wrong, nothing computed, written or moved."""
EXIT_FAULT = 3
"""A fault during motion or a lost device: motors at zero, the fault recorded and reported."""


class UsageError(InputError):
    """Bad command-line input, of any command: reported as one line, exit status 2."""


def number_arg(
    name: str, lo: float | None = None, hi: float | None = None, strict: bool = True
) -> Callable[[str], float]:
    """An argparse ``type`` for a finite number flag ``name`` within optional bounds.

    ``lo`` is exclusive when ``strict`` (``--rate 0`` refused), inclusive otherwise; ``hi`` is
    inclusive.  A bad value becomes argparse's one-line error (exit status 2 from the CLI).

    Examples
    --------
    >>> number_arg("--rate", 0)("1000")
    1000.0
    """

    def conv(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"{name} must be finite, got {text!r}")
        if lo is not None and (v <= lo if strict else v < lo):
            what = ("positive" if lo == 0 else f"> {lo:g}") if strict else f">= {lo:g}"
            raise argparse.ArgumentTypeError(f"{name} must be {what}, got {text!r}")
        if hi is not None and v > hi:
            raise argparse.ArgumentTypeError(f"{name} must be <= {hi:g}, got {text!r}")
        return v

    return conv


def seed_arg(text: str) -> int:
    """An argparse ``type`` for ``--seed``: an integer in [0, 2**32).

    Examples
    --------
    >>> seed_arg("7")
    7
    """
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seed must be an integer, got {text!r}") from None
    if not 0 <= v < 2**32:
        raise argparse.ArgumentTypeError(f"--seed must be in 0..4294967295, got {text!r}")
    return v


def record_id(name: str) -> Callable[[str], int]:
    """An argparse ``type`` for a database record number ``name`` (``--patient-id``,
    ``--session``): an integer in [1, 2**63), what every store's INTEGER key holds.

    Examples
    --------
    >>> record_id("--session")("3")
    3
    """
    return int_arg(name, 1, 2**63 - 1)


def int_arg(name: str, lo: int, hi: int) -> Callable[[str], int]:
    """An argparse ``type`` for an integer flag ``name`` in ``[lo, hi]``.

    Examples
    --------
    >>> int_arg("--counts-per-rev", 1, 2**24)("8192")
    8192
    """

    def conv(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            msg = f"{name} must be an integer, got {text[:40]!r}"
            raise argparse.ArgumentTypeError(msg) from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{name} must be in {lo}..{hi}, got {text[:40]}")
        return v

    return conv


# ------------------------------------------------------------ joint models (--plant, --hip-model)

MAX_FILE_BYTES = 1_000_000
"""A model or controller file is a few kB; anything beyond 1 MB is not one (and is not read)."""


def shown(text: str, limit: int = 80) -> str:
    """``repr(text)``, abbreviated: an error line names the input, never thousands of chars."""
    return repr(text) if len(text) <= limit else repr(text[: limit - 3] + "...")


def read_small_text(path_text: str, what: str, limit: int = MAX_FILE_BYTES) -> str:
    """The UTF-8 text of a small regular file, reading at most ``limit + 1`` bytes.

    Raises :class:`UsageError` naming ``what`` for a missing file, a folder, a device or
    pipe (``/dev/zero`` never ends), a file over ``limit``, an empty or a non-UTF-8 file.
    """
    named = shown(path_text)
    path = Path(path_text)
    try:
        if not path_text or not path.exists():
            raise UsageError(f"cannot read {what} {named}: no such file")
        if path.is_dir():
            raise UsageError(f"cannot read {what} {named}: it is a directory")
        if not path.is_file():
            raise UsageError(f"cannot read {what} {named}: not a regular file")
        with path.open("rb") as fh:
            data = fh.read(limit + 1)
    except OSError as exc:
        raise UsageError(f"cannot read {what} {named}: {exc.strerror or exc}") from None
    if len(data) > limit:
        raise UsageError(f"{what} {named} is larger than {limit:,} bytes")
    if not data.strip():
        raise UsageError(f"{what} {named} is empty")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise UsageError(f"{what} {named} is not UTF-8 text") from None


def load_model_file(path_text: str) -> JointModel:
    """A third-order model saved by ``imrac identify --save`` (JSON with ``b`` and ``a``)."""
    from ..plants import JointModel, PlantError

    path = Path(path_text)
    try:
        text = read_small_text(path_text, "model file")
    except UsageError as exc:
        raise PlantError(str(exc)) from None
    name = shown(path.name)
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise PlantError(f"model file {name} is not JSON: {exc}") from None
    except RecursionError:  # [[[[... nested deeper than the parser's recursion limit
        raise PlantError(f"model file {name} is not a model: JSON nested too deeply") from None
    if not isinstance(doc, dict) or "b" not in doc or "a" not in doc:
        raise PlantError(f"model file {name} needs keys 'b' and 'a' (as imrac identify saves)")
    a = doc["a"]
    if not isinstance(a, list) or len(a) != 4:
        raise PlantError(f"model file {name}: 'a' must list the 4 coefficients a1..a4")
    values = []
    for x in (doc["b"], *a):
        # bool is an int to float(); a string "1" is not a number in a JSON model.
        if isinstance(x, bool) or not isinstance(x, int | float):
            raise PlantError(f"model file {name}: coefficients must be numbers")
        try:
            values.append(float(x))
        except OverflowError:  # an integer with hundreds of digits
            raise PlantError(f"model file {name}: coefficient out of range") from None
    b, a1, a2, a3, a4 = values
    return JointModel(b, a1, a2, a3, a4, name=f"file:{path.name}")


def parse_plant(text: str) -> JointModel:
    """A preset name, five coefficients ``b,a1,a2,a3,a4``, or ``file:model.json``."""
    from ..plants import PRESETS, JointModel, PlantError, get_preset

    if text in PRESETS:
        return get_preset(text)
    if text.startswith("file:"):
        return load_model_file(text[len("file:") :])
    parts = text.split(",")
    if len(parts) == 5:
        values = []
        for name, raw in zip(("b", "a1", "a2", "a3", "a4"), parts, strict=True):
            try:
                values.append(float(raw))
            except ValueError:
                raise PlantError(
                    f"plant coefficient {name} is not a number: {shown(raw, 40)}"
                ) from None
        b, a1, a2, a3, a4 = values
        return JointModel(b, a1, a2, a3, a4, name=text)
    return get_preset(text)  # raises with the list of presets


def joint_model_args(args: argparse.Namespace) -> dict[str, Any]:
    """``--hip-model`` / ``--knee-model`` as JointModels (presets, coefficients, ``file:``)."""
    from ..plants import PlantError

    out: dict[str, Any] = {}
    for joint in ("hip", "knee"):
        text = getattr(args, f"{joint}_model", None)
        if text:
            try:
                out[joint] = parse_plant(text)
            except PlantError as exc:
                raise UsageError(f"--{joint}-model: {exc}") from None
    return out


def joint_gains(
    flag: str, text: str, family: str, *, what: str = "gain"
) -> dict[str, tuple[float, ...]]:
    """``hip:K=5.3,Lambda=19.9;knee:K=2.7,Lambda=8.9`` (the one text format of gains,
    :func:`imrac.control.parse_joint_gains`) as values per joint, in the order of the
    ``family``'s law; items with no joint apply to both."""
    from ..control import ControllerError, parse_joint_gains

    names = FAMILY_GAINS[family]
    try:
        per_joint = parse_joint_gains(text, names, what=what)
    except ControllerError as exc:
        raise UsageError(f"{flag}: {exc}") from None
    return {j: tuple(g[n] for n in names) for j, g in per_joint.items()}


def existing_db(db: str, hint: str = "") -> str:
    """A reading command's ``--db``: an SQLite file must already be a database (opening an
    empty or foreign file would make it one: reading never creates); a database URL is left
    to the store.  ``hint`` ends the message (where a database comes from)."""
    if "://" in db and not db.startswith("sqlite:///"):
        return db
    path = Path(db[len("sqlite:///") :] if db.startswith("sqlite:///") else db)
    if not path.is_file():
        raise UsageError(f"--db {shown(str(path))} is no database file{hint}")
    try:
        with path.open("rb") as fh:
            head = fh.read(16)
    except OSError as exc:
        raise UsageError(f"--db {shown(str(path))}: {exc.strerror or exc}") from None
    if head != b"SQLite format 3\x00":
        raise UsageError(f"--db {shown(str(path))} is no database (not an SQLite file){hint}")
    return db


# --------------------------------------- controller files (--controller-file) and the design cache


def design_progress(msg: str) -> None:
    """A design's progress line on stderr (a design takes seconds to minutes)."""
    print(f"imrac design: {msg}", file=sys.stderr, flush=True)


def load_controller_file(path: str, models: dict[str, JointModel] | None = None,
                         rate_hz: float | None = None) -> ControllerSpec:  # fmt: skip
    """Read and validate a controller file; with ``models``/``rate_hz``, refuse a file made
    for other models or another rate."""
    from ..experiments import ControllerSpec, SpecError

    p = Path(path)
    if not p.is_file():
        raise UsageError(f"--controller-file {path}: not a readable file")
    try:
        if p.stat().st_size > MAX_FILE_BYTES:
            raise UsageError(f"--controller-file {path}: larger than 1 MB, not a controller")
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"--controller-file {path}: cannot read it ({exc})") from None
    if not text.strip():
        raise UsageError(f"--controller-file {path}: the file is empty")
    try:
        spec = ControllerSpec.from_json(text)
        if models is not None:
            spec.check_models(models)
    except SpecError as exc:
        raise UsageError(f"--controller-file {path}: {exc}") from None
    except RecursionError:  # [[[[... deeper than the JSON parser's recursion limit
        raise UsageError(f"--controller-file {path}: JSON nested too deeply") from None
    if rate_hz is not None and abs(spec.rate_hz - rate_hz) > 1e-9 * rate_hz:
        raise UsageError(
            f"--controller-file {path}: designed for {spec.rate_hz:g} Hz, the loop runs at "
            f"{rate_hz:g} Hz (imrac design --rate {rate_hz:g})"
        )
    return spec


def with_design(cfg: GaitExperiment, controller_file: str | None, quiet: bool = False
                ) -> GaitExperiment:  # fmt: skip
    """``cfg`` with its ``design`` set when a controller needs one (``imrac``, ``pd``): the
    controller file (checked against the models and rate) or the cached design."""
    import dataclasses

    from ..experiments import design_settings
    from ..store import cached_design

    if controller_file is not None:
        spec = load_controller_file(controller_file, cfg.joint_models(), 1.0 / cfg.dt)
        return dataclasses.replace(cfg, design=spec)
    if not ({"imrac", "pd"} & set(cfg.controllers)) or cfg.design is not None:
        return cfg
    spec = cached_design(cfg.joint_models(), design_settings(cfg),
                         progress=None if quiet else design_progress)  # fmt: skip
    return dataclasses.replace(cfg, design=spec)


# ------------------------------------------------------------------------------ signals


@contextlib.contextmanager
def stop_signals(on_usr1: Callable[[], None] | None = None) -> Iterator[threading.Event]:
    """While the block runs, SIGINT and SIGTERM set the yielded event (the loop then commands
    zero and returns) and SIGUSR1 calls ``on_usr1``; the previous handlers come back after."""
    stop = threading.Event()

    def on_stop(_signum: int, _frame: FrameType | None) -> None:
        stop.set()

    def on_user(_signum: int, _frame: FrameType | None) -> None:
        if on_usr1 is not None:
            on_usr1()

    wanted = [(signal.SIGINT, on_stop), (signal.SIGTERM, on_stop)]
    if on_usr1 is not None:
        wanted.append((signal.SIGUSR1, on_user))
    old = {sig: signal.signal(sig, handler) for sig, handler in wanted}
    try:
        yield stop
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
