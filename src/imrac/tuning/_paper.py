"""Gains printed in the papers, by preset (the numbers themselves: :mod:`imrac.papers`)."""

from __future__ import annotations

from collections.abc import Mapping

from ..papers import TABLE2_2019, TABLE3_2023, TABLE4_2023

__all__ = ["PAPER_GAINS", "paper_gains"]

# preset -> [(controller, source, gains)], exactly as printed (typed in once, in
# :mod:`imrac.papers`).
PAPER_GAINS: Mapping[str, list[tuple[str, str, dict[str, float]]]] = {
    "amiri2019:hip": [("pid", "2019 Table 2 (Z-N)", dict(TABLE2_2019["hip"]))],
    "amiri2019:knee": [("pid", "2019 Table 2 (Z-N)", dict(TABLE2_2019["knee"]))],
    "amiri2023:hip": [
        ("pd", "2023 Table 3 (GA)", dict(TABLE3_2023["hip"])),
        ("pd", "2023 Table 4 (PSO)", dict(TABLE4_2023["hip"])),
    ],
    "amiri2023:knee": [
        ("pd", "2023 Table 3 (GA)", dict(TABLE3_2023["knee"])),
        ("pd", "2023 Table 4 (PSO)", dict(TABLE4_2023["knee"])),
    ],
}


def paper_gains(preset: str, source_contains: str) -> dict[str, float]:
    """The printed gains of ``preset`` whose source mentions ``source_contains``.

    Examples
    --------
    >>> paper_gains("amiri2023:hip", "PSO")
    {'K': 5.3422, 'Lambda': 19.9215}
    """
    for _, source, gains in PAPER_GAINS[preset]:
        if source_contains in source:
            return dict(gains)
    raise KeyError(f"no printed gains for {preset} from {source_contains!r}")
