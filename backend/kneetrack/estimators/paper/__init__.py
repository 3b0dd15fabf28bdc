"""The paper's method (Jakob et al. 2013): functional calibration, one EKF per segment, eq. 15.

``--method paper``: needs the still-standing and AA-rotation calibration; not causal (the gyro
bias is the trial's mean). The EKF is ``ekf.py``, the pipeline around it ``method.py``.
"""

from __future__ import annotations

from typing import Any

from kneetrack.calibration import Calibration
from kneetrack.errors import CalibrationError
from kneetrack.estimators.base import EstimatorOutput, Progress, own_params
from kneetrack.estimators.paper.params import PaperEkfParams
from kneetrack.estimators.registry import register
from kneetrack.recording import Recording


class PaperEstimator:
    """The paper's EKF per segment and the knee angle of eq. 15 (``params["paper"]``: PaperEkfParams)."""

    name = "paper"
    label = "Paper EKF (Jakob 2013)"
    params_type = PaperEkfParams
    needs_calibration = True
    out_of_range_hint = ("the paper method's angle has drifted (it integrates the gyroscopes with the trial-mean "
                         "bias, and its angles are not corrected by the accelerometers). Use --method fusion.")

    def run(self, trial: Recording, calibration: Calibration | None, params: dict[str, Any],
            progress: Progress | None = None) -> EstimatorOutput:
        from kneetrack.estimators.paper.method import knee_angle_paper  # compiles the EKF: only when run

        if calibration is None:
            raise CalibrationError("the paper method needs the still-standing and AA-rotation calibration trials.")
        if progress is not None:
            progress(0.2)
        angle_deg, health = knee_angle_paper(trial, calibration, own_params(self, params))
        return EstimatorOutput(angle_deg, calibration, health)


register(PaperEstimator())
