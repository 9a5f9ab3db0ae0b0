"""imrac.papers: every printed number in one place, and every room reading it from there.

The expected values are typed here again from the papers (2019 Tables 1-3, 2023 Tables 2-6
and the text of §3.2-3.3 and §6), independently of the module under test.
"""

from __future__ import annotations

import pytest

from imrac import papers
from imrac.experiments import PAPER_INITIAL_GAINS
from imrac.papers import PAPER_GAINS, paper_gains
from imrac.plants import PRESET_SOURCES, PRESETS

TABLES = [
    papers.TABLE1_2019,
    papers.TABLE2_2019,
    papers.TABLE3_2019,
    papers.TABLE2_2023,
    papers.TABLE3_2023,
    papers.TABLE4_2023,
    papers.FINAL_OBJECTIVE_2023,
    papers.CONVERGENCE_ITERATIONS_2023,
    papers.TABLE5_2023,
    papers.TABLE6_2023,
    papers.HIP_RMS_REDUCTION_2023,
]


def test_every_table_is_a_read_only_mapping_with_a_source() -> None:
    for table in TABLES:
        assert len(table) == len(dict(table)) > 0
        assert dict(table.items()) == dict(table.data)
        assert table.source.paper in (papers.SRC_2019, papers.SRC_2023)
        assert table.source.section.startswith("§")
        with pytest.raises(TypeError):
            table["x"] = 1  # type: ignore[index]
    assert str(papers.TABLE5_2023.source) == (
        "Amiri, Ramli, Barari, Mathematics 11 (2023) 1564, Table 5 (§6)"
    )
    assert papers.TABLE6_2023 == {
        "mrac": {"hip": (0.2, 0.079, 0.0929), "knee": (0.3450, 0.0823, 0.1074)},
        "imrac-zn": {"hip": (0.1611, 0.0375, 0.0593), "knee": (0.3118, 0.0724, 0.1100)},
        "imrac": {"hip": (0.0488, 0.0079, 0.01318), "knee": (0.1096, 0.0199, 0.0328)},
    }
    assert papers.WALK_DURATION_2023.value == 78.0
    assert papers.AE_BOUND_2019.value == 0.05


def test_plant_presets_are_the_printed_models() -> None:
    expected = {
        "amiri2019:hip": (52.1017, 0.001, 0.4396, 3.1604, 8.9409),
        "amiri2019:knee": (52.1017, 0.001, 0.1321, 1.1838, 3.4727),
        "amiri2023:hip": (26.4499, 0.001, 0.2362, 1.606, 4.6603),
        "amiri2023:knee": (25.9909, 0.001, 0.0641, 0.5658, 1.7326),
    }
    assert list(PRESETS) == list(expected)
    for name, coeffs in expected.items():
        m = PRESETS[name]
        assert (m.b, m.a1, m.a2, m.a3, m.a4) == coeffs and m.name == name
    assert (
        PRESET_SOURCES["amiri2019:knee"] == "Amiri, Ramli, Ibrahim, IEEE Access 7 (2019), Table 1"
    )
    assert PRESET_SOURCES["amiri2023:hip"] == (
        "Amiri, Ramli, Barari, Mathematics 11 (2023) 1564, Table 2"
    )


def test_printed_gains_and_the_papers_initial_gains() -> None:
    assert paper_gains("amiri2019:knee", "Z-N") == {"Kp": 2.1933, "Ki": 3.9952, "Kd": 0.1823}
    assert paper_gains("amiri2023:hip", "GA") == {"K": 1.6017, "Lambda": 2.1741}
    assert paper_gains("amiri2023:knee", "PSO") == {"K": 6.9391, "Lambda": 22.4260}
    assert [s for _, s, _ in PAPER_GAINS["amiri2023:hip"]] == [
        "2023 Table 3 (GA)",
        "2023 Table 4 (PSO)",
    ]
    # 2023: the hip from PSO (Table 4), the knee from GA (Table 3), as the paper chooses
    # after Table 5; 2019: Z-N (Table 2).
    assert PAPER_INITIAL_GAINS == {
        "amiri2023": {"hip": (5.3422, 19.9215), "knee": (2.7663, 8.9214)},
        "amiri2019": {"hip": (5.2522, 9.9557, 0.3898), "knee": (2.1933, 3.9952, 0.1823)},
    }
    # A copy: changing what a caller got does not change the printed table.
    g = paper_gains("amiri2023:hip", "PSO")
    g["K"] = 0.0
    assert papers.TABLE4_2023["hip"]["K"] == 5.3422
