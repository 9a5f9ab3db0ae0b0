"""System identification: joint models ``b / a(s)`` from recorded voltage and angle."""

from ._data import (
    MAX_CSV_BYTES,
    MAX_SAMPLES,
    IdentificationData,
    IdentificationError,
    parse_identification_csv,
    read_identification_csv,
)
from ._estimate import (
    IDENTIFY_METHODS,
    IdentificationResult,
    ResidualAnalysis,
    fit_percent,
    identify,
)
from ._excite import EXCITATION_SIGNALS, ExcitationPlayer, excitation_signal
from ._model import MAX_ORDER, ModelStructure

__all__ = [
    "EXCITATION_SIGNALS",
    "IDENTIFY_METHODS",
    "MAX_CSV_BYTES",
    "MAX_ORDER",
    "MAX_SAMPLES",
    "ExcitationPlayer",
    "IdentificationData",
    "IdentificationError",
    "IdentificationResult",
    "ModelStructure",
    "ResidualAnalysis",
    "excitation_signal",
    "fit_percent",
    "identify",
    "parse_identification_csv",
    "read_identification_csv",
]
