"""Stage 6: replay a script, measure the result, write the validation report.

``validate_script`` (:mod:`.validate`) orchestrates; ``make_report`` (:mod:`.assess`) compares,
``write_report`` (:mod:`.write`) writes; :mod:`.markdown` formats ``report.md``; :mod:`.metrics`,
:mod:`.model_info`, :mod:`.release`, :mod:`.plots`, :mod:`.vtk_out` as named. Re-exported lazily
(no replay or plotting import until used).
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "CRITERIA": "cad2pfc.report.criteria",
    "Criterion": "cad2pfc.report.assess",
    "MetricDoc": "cad2pfc.report.criteria",
    "Report": "cad2pfc.report.assess",
    "make_report": "cad2pfc.report.assess",
    "measured_delta": "cad2pfc.report.assess",
    "write_report": "cad2pfc.report.write",
    "validate_script": "cad2pfc.report.validate",
}

__all__ = list(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'cad2pfc.report' has no attribute {name!r}")
