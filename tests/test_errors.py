"""One error hierarchy (issue 17): every exception class imrac defines derives from
``imrac.errors.ImracError``; bad input is an ``InputError`` (also a ``ValueError``), a device
fault a ``DeviceError``; the CLI maps the first to one line and exit 2, the second to exit 3."""

from __future__ import annotations

import argparse
import importlib
import inspect
import pkgutil

import pytest

import imrac
from imrac.errors import DeviceError, ImracError, InputError

# Modules that need a service or optional tool to import are still imported: none is skipped.
MODULES = sorted(m.name for m in pkgutil.walk_packages(imrac.__path__, "imrac."))


def _defined_exceptions() -> dict[str, type[BaseException]]:
    found: dict[str, type[BaseException]] = {}
    for name in MODULES:
        if name.endswith("__main__"):
            continue
        mod = importlib.import_module(name)
        for attr, obj in vars(mod).items():
            if (inspect.isclass(obj) and issubclass(obj, BaseException)
                    and obj.__module__ == name):  # fmt: skip
                found[f"{name}.{attr}"] = obj
    return found


def test_every_imrac_exception_has_the_common_base() -> None:
    found = _defined_exceptions()
    # The hierarchy's own classes and the rooms' errors: 20 and more.
    assert len(found) >= 20, sorted(found)
    strays = [name for name, cls in found.items() if not issubclass(cls, ImracError)]
    assert strays == [], f"exceptions outside imrac.errors.ImracError: {strays}"
    for name, cls in found.items():
        if cls in (ImracError, InputError, DeviceError):
            continue
        # Exactly one branch: bad input or a device fault.
        assert issubclass(cls, InputError) != issubclass(cls, DeviceError), name


def test_the_command_line_has_one_usage_error() -> None:
    import importlib
    import inspect
    import pkgutil

    import imrac.cli

    errors = set()
    for info in pkgutil.iter_modules(imrac.cli.__path__):
        if info.name == "__main__":
            continue  # running it runs the command line
        module = importlib.import_module(f"imrac.cli.{info.name}")
        for _name, obj in vars(module).items():
            if (
                inspect.isclass(obj)
                and issubclass(obj, Exception)
                and obj.__module__.startswith("imrac.cli")
            ):
                errors.add(obj)
    assert errors == {imrac.cli.UsageError}
    assert issubclass(imrac.cli.UsageError, InputError)


@pytest.mark.parametrize(
    ("raised", "status"),
    [
        (lambda: __import__("imrac.plants", fromlist=["x"]).PlantError("bad a1"), 2),
        (lambda: __import__("imrac.store", fromlist=["x"]).StoreError("no such db"), 2),
        (lambda: __import__("imrac.hw.transport", fromlist=["x"]).LinkError("link lost"), 3),
        (lambda: __import__("imrac.hw.avr", fromlist=["x"]).HarnessError("simavr died"), 3),
    ],
)
def test_the_cli_maps_the_branches_to_their_exit_status(
    raised: object, status: int, capsys: pytest.CaptureFixture[str]
) -> None:
    from imrac.cli import run

    exc = raised()  # type: ignore[operator]

    def command(_args: argparse.Namespace) -> int:
        raise exc

    assert run(argparse.Namespace(func=command)) == status
    assert capsys.readouterr().err == f"imrac: error: {exc}\n"


def test_an_error_that_is_not_imracs_is_not_hidden() -> None:
    from imrac.cli import run

    def command(_args: argparse.Namespace) -> int:
        raise KeyError("a bug")

    with pytest.raises(KeyError):
        run(argparse.Namespace(func=command))


@pytest.mark.parametrize(
    "make",
    [
        lambda dt: __import__("imrac.control", fromlist=["x"]).PD(1.0, 0.1, dt=dt),
        lambda dt: __import__("imrac.sim", fromlist=["x"]).sample_times(1.0, dt),
        lambda dt: (
            __import__("imrac.plants", fromlist=["x"])
            .LegModel(
                __import__("imrac.plants", fromlist=["x"]).virtual_leg(
                    "amiri2023:hip", "amiri2023:knee"
                )
            )
            .discretize(dt)
        ),
        lambda dt: __import__("imrac.hw.virtual", fromlist=["x"]).VirtualLeg(dt=dt),
    ],
)
@pytest.mark.parametrize("dt", [0.0, -1e-3, float("nan"), float("inf"), "1ms"])
def test_a_bad_period_is_one_kind_of_error_in_every_room(make: object, dt: object) -> None:
    # "dt must be positive" was checked in many places with bare ValueErrors among the rooms'
    # errors; now one check (imrac._checks.check_period) raising the room's InputError.
    with pytest.raises(InputError, match="dt must be"):
        make(dt)  # type: ignore[operator]
