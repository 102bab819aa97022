"""Identification: the problem, identifiers, identifiability, uncertainty and metrics.

``calibrate(robot, dataset, method=...)`` is the one call (optim/calibration.py). Core modules
import only ``calsim.models``; ``calsim.optim.studies`` (experiments that simulate and identify)
also imports ``calsim.sim``. Public names are loaded on first use, so importing is cheap.
"""

from calsim.models.exports import lazy_exports

__getattr__, __all__ = lazy_exports(
    __name__,
    {
        "calibrate": "calibration", "Calibration": "calibration", "prepare": "calibration",
        "Problem": "problem", "DEFAULT_BUDGET": "budget",
        "METHODS": "registry", "DEFAULT_METHOD": "defaults", "get_method": "registry",
        "MODELS": "idmodels", "DEFAULT_MODEL": "defaults", "get_model": "idmodels", "build_model": "idmodels",
        "Result": "result", "StopReason": "result", "History": "result",
        "analyse": "identifiability", "IdentifiabilityReport": "identifiability",
        "parameter_uncertainty": "uncertainty",
    },
)
