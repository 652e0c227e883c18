"""Calibration of the robot model from recordings (actuator positions and measured tips).

See docs/calibration.md: the quasi-static tendon model (:class:`TendonModel`), the recording
format (:func:`read_recording`), the fit (:func:`calibrate`) and its report.
"""

from contiplan.calibration.model import Prediction, TendonModel, observe

__all__ = ["Prediction", "TendonModel", "observe"]
