"""Calibration of the robot model from recordings (actuator positions and measured tips).

See docs/calibration.md: the quasi-static tendon model (:class:`TendonModel`), the recording
format (:func:`read_recording`), the fit (:func:`calibrate`) and its report.
"""

from contiplan.calibration.fit import (
    DEFAULT_GROUPS,
    GROUPS,
    CalibrationResult,
    Errors,
    Fit,
    FittedValue,
    calibrate,
    fit_model,
    parse_groups,
    tip_errors,
)
from contiplan.calibration.model import Prediction, TendonModel, observe, predict
from contiplan.calibration.recording import Recording, read_recording, write_recording, write_tips
from contiplan.calibration.report import REPORT_FORMAT, plot_calibration, report_dict

__all__ = [
    "DEFAULT_GROUPS",
    "GROUPS",
    "REPORT_FORMAT",
    "CalibrationResult",
    "Errors",
    "Fit",
    "FittedValue",
    "Prediction",
    "Recording",
    "TendonModel",
    "calibrate",
    "fit_model",
    "observe",
    "parse_groups",
    "plot_calibration",
    "predict",
    "read_recording",
    "report_dict",
    "tip_errors",
    "write_recording",
    "write_tips",
]
