"""Every number the two papers print, each with the table or passage it comes from.

The one place the papers' numbers are typed in (pure data: it imports nothing of imrac, so
every room may read it).  :mod:`imrac.plants` builds its presets from the joint models,
:mod:`imrac.experiments` takes the printed initial gains from here, :data:`PAPER_GAINS` lists
the printed gains by preset (``imrac demo``), and :mod:`imrac.reproduce` compares its results
with all of them.

Each table is a :class:`PrintedTable`: a read-only mapping with the same keys and values as
the printed table, and its :class:`Source` (paper, table or passage, section).  Single
numbers printed in the text are :class:`PrintedNumber`.  Pages are not given: the project's
copies of the papers (text extractions) carry no page breaks, and a guessed page would be a
wrong citation; the section locates each number instead.

Examples
--------
>>> TABLE6_2023["imrac"]["hip"]
(0.0488, 0.0079, 0.01318)
>>> str(TABLE6_2023.source)
'Amiri, Ramli, Barari, Mathematics 11 (2023) 1564, Table 6 (§6)'
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Generic, TypeVar

__all__ = [
    "AE_BOUND_2019",
    "CONVERGENCE_ITERATIONS_2023",
    "FINAL_OBJECTIVE_2023",
    "HIP_RMS_REDUCTION_2023",
    "PAPER_GAINS",
    "SRC_2019",
    "SRC_2023",
    "TABLE1_2019",
    "TABLE2_2019",
    "TABLE2_2023",
    "TABLE3_2019",
    "TABLE3_2023",
    "TABLE4_2023",
    "TABLE5_2023",
    "TABLE6_2023",
    "WALK_DURATION_2023",
    "PrintedNumber",
    "PrintedTable",
    "Source",
    "paper_gains",
]

SRC_2019 = "Amiri, Ramli, Ibrahim, IEEE Access 7 (2019)"
SRC_2023 = "Amiri, Ramli, Barari, Mathematics 11 (2023) 1564"

K = TypeVar("K")
V = TypeVar("V")


@dataclass(frozen=True)
class Source:
    """Where a printed number is: the paper, its table or passage, and the section.

    Attributes
    ----------
    paper : str
        Citation (:data:`SRC_2019` or :data:`SRC_2023`).
    where : str
        ``"Table 5"``, or the passage of the text (``"text below Fig 2"``).
    section : str
        The paper's section (``"§3.2"``; the 2019 paper numbers its sections in Roman).
    """

    paper: str
    where: str
    section: str

    def __str__(self) -> str:
        return f"{self.paper}, {self.where} ({self.section})"


@dataclass(frozen=True, eq=False)
class PrintedTable(Mapping[K, V], Generic[K, V]):
    """A printed table: a read-only mapping of its numbers, with their :class:`Source`."""

    data: Mapping[K, V]
    source: Source

    def __getitem__(self, key: K) -> V:
        return self.data[key]

    def __iter__(self) -> Iterator[K]:
        return iter(self.data)

    def __len__(self) -> int:
        return len(self.data)


@dataclass(frozen=True)
class PrintedNumber:
    """One number printed in a paper's text, with its :class:`Source`."""

    value: float
    source: Source


# --- 2019: Amiri, Ramli, Ibrahim, IEEE Access 7 (2019) --------------------------------------
# Table 1 (§III): G(s) = b / (a1 s³ + a2 s² + a3 s + a4); values (b, a1, a2, a3, a4).
TABLE1_2019: PrintedTable[str, tuple[float, float, float, float, float]] = PrintedTable(
    {
        "hip": (52.1017, 0.001, 0.4396, 3.1604, 8.9409),
        "knee": (52.1017, 0.001, 0.1321, 1.1838, 3.4727),
    },
    Source(SRC_2019, "Table 1", "§III"),
)
# Table 2 (§IV): Z-N PID gains from Algorithm 1 and eqs 30-32.
TABLE2_2019: PrintedTable[str, Mapping[str, float]] = PrintedTable(
    {
        "hip": {"Kp": 5.2522, "Ki": 9.9557, "Kd": 0.3898},
        "knee": {"Kp": 2.1933, "Ki": 3.9952, "Kd": 0.1823},
    },
    Source(SRC_2019, "Table 2", "§IV"),
)
# Table 3 (§VII): {controller: {joint: (ME, AE, RMS)}}, rad.
TABLE3_2019: PrintedTable[str, Mapping[str, tuple[float, float, float]]] = PrintedTable(
    {
        "mrac": {"hip": (0.2, 0.079, 0.0929), "knee": (0.3450, 0.0823, 0.1074)},
        "imrac": {"hip": (0.0488, 0.0079, 0.0131), "knee": (0.1096, 0.0199, 0.0238)},
    },
    Source(SRC_2019, "Table 3", "§VII"),
)
# §VII: "Average Error (AE) follows the same trend with ME and does not exceed 0.05".
AE_BOUND_2019 = PrintedNumber(0.05, Source(SRC_2019, "text on Table 3", "§VII"))

# --- 2023: Amiri, Ramli, Barari, Mathematics 11 (2023) 1564 ---------------------------------
# Table 2 (§2.3): the identified joint models, values (b, a1, a2, a3, a4).
TABLE2_2023: PrintedTable[str, tuple[float, float, float, float, float]] = PrintedTable(
    {
        "hip": (26.4499, 0.001, 0.2362, 1.606, 4.6603),
        "knee": (25.9909, 0.001, 0.0641, 0.5658, 1.7326),
    },
    Source(SRC_2023, "Table 2", "§2.3"),
)
# Table 3 (§3.2): PD gains u = K(e + Λ ė) tuned by GA.
TABLE3_2023: PrintedTable[str, Mapping[str, float]] = PrintedTable(
    {
        "hip": {"K": 1.6017, "Lambda": 2.1741},
        "knee": {"K": 2.7663, "Lambda": 8.9214},
    },
    Source(SRC_2023, "Table 3", "§3.2"),
)
# Table 4 (§3.3): PD gains tuned by PSO.
TABLE4_2023: PrintedTable[str, Mapping[str, float]] = PrintedTable(
    {
        "hip": {"K": 5.3422, "Lambda": 19.9215},
        "knee": {"K": 6.9391, "Lambda": 22.4260},
    },
    Source(SRC_2023, "Table 4", "§3.3"),
)
# Final objective values: §3.2 (below Fig 2, GA) and §3.3 (below Fig 4, PSO).
FINAL_OBJECTIVE_2023: PrintedTable[tuple[str, str], float] = PrintedTable(
    {
        ("hip", "ga"): 9.7e-6,
        ("knee", "ga"): 1.1e-4,
        ("hip", "pso"): 8.7e-8,
        ("knee", "pso"): 1.5e-5,
    },
    Source(SRC_2023, "text below Figs 2 and 4", "§3.2-3.3"),
)
# Iterations to converge: "GA needs 166 iterations" (§3.2), "after 70 and 50 iterations" (§3.3).
CONVERGENCE_ITERATIONS_2023: PrintedTable[tuple[str, str], int] = PrintedTable(
    {
        ("hip", "ga"): 166,
        ("knee", "ga"): 166,
        ("hip", "pso"): 70,
        ("knee", "pso"): 50,
    },
    Source(SRC_2023, "text below Figs 2 and 4", "§3.2-3.3"),
)
# Table 5 (§6): (AE in rad, rise time in s) of the unit-step responses.
TABLE5_2023: PrintedTable[tuple[str, str], tuple[float, float]] = PrintedTable(
    {
        ("hip", "ga"): (0.0511, 1.2411),
        ("hip", "pso"): (0.0485, 1.1967),
        ("hip", "zn"): (0.0585, 1.3406),
        ("knee", "ga"): (0.0302, 1.1366),
        ("knee", "pso"): (0.03211, 1.1500),
        ("knee", "zn"): (0.04448, 1.1954),
    },
    Source(SRC_2023, "Table 5", "§6"),
)
# Table 6 (§6): {controller: {joint: (ME, AE, RMS)}}, rad.
TABLE6_2023: PrintedTable[str, Mapping[str, tuple[float, float, float]]] = PrintedTable(
    {
        "mrac": {"hip": (0.2, 0.079, 0.0929), "knee": (0.3450, 0.0823, 0.1074)},
        "imrac-zn": {"hip": (0.1611, 0.0375, 0.0593), "knee": (0.3118, 0.0724, 0.1100)},
        "imrac": {"hip": (0.0488, 0.0079, 0.01318), "knee": (0.1096, 0.0199, 0.0328)},
    },
    Source(SRC_2023, "Table 6", "§6"),
)
# §6, below Table 6: "it is 86% and 78% less than MRAC and IMRAC-ZN for the hip".
HIP_RMS_REDUCTION_2023: PrintedTable[str, float] = PrintedTable(
    {"mrac": 0.86, "imrac-zn": 0.78}, Source(SRC_2023, "text below Table 6", "§6")
)
# §6: "He is asked to walk forward for 78 s" (2019 prints no duration).
WALK_DURATION_2023 = PrintedNumber(78.0, Source(SRC_2023, "text on Fig 7", "§6"))


# preset -> [(controller, source, gains)], exactly as printed (typed in once, above).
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
