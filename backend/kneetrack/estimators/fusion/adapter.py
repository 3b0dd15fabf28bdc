"""The fusion method as an ``Estimator`` (``--method fusion``, the default): with a still + AA
calibration (its flexion axes refined by the trial's own hinge fit), or calibrated from the
motion itself when given none. The filters are ``estimator.py``; see docs/method.md."""

from __future__ import annotations

from typing import Any

import numpy as np

from kneetrack.calibration import Calibration
from kneetrack.estimators.base import NOT_FITTED, EstimatorOutput, Progress, in_packets, own_params
from kneetrack.estimators.fusion.params import FusionParams
from kneetrack.estimators.registry import register
from kneetrack.recording import Recording


def _ignore(fraction: float) -> None:
    """No one watches the progress."""


class FusionEstimator:
    """VQF inclinations of both segments and the hinge constraint (``params["fusion"]``: FusionParams;
    ``params["refine_axes"]`` False keeps a still + AA calibration's axes as they are)."""

    name = "fusion"
    label = "Fusion (default)"
    params_type = FusionParams
    needs_calibration = False
    out_of_range_hint = ("the calibration does not belong to these sensors, or thigh and shank were swapped. "
                         "Check which file is the thigh's and which the shank's, and that the still + AA recordings "
                         "are of these sensors as strapped for this trial (or process without them: calibration "
                         "from the motion).")

    def run(self, trial: Recording, calibration: Calibration | None, params: dict[str, Any],
            progress: Progress | None = None) -> EstimatorOutput:
        report = progress or _ignore
        fusion_params = own_params(self, params)
        if calibration is None:
            angle_deg, cal, health, warnings = calibrated_from_motion(trial, fusion_params, report,
                                                                      packets=progress is not None)
            return EstimatorOutput(angle_deg, cal, health, warnings)
        return with_calibration(trial, calibration, fusion_params, params, progress)


def with_calibration(trial: Recording, calibration: Calibration, fusion_params: FusionParams,
                     params: dict[str, Any], progress: Progress | None) -> EstimatorOutput:
    """The filters with a given calibration: a still + AA one (axes refined, unless turned off),
    or one from the motion passed in (then finished as the calibration from the motion is)."""
    from kneetrack.estimators.fusion import StreamingKneeEstimator

    report = progress or _ignore
    cal, fit = refined_axes(trial, calibration, params)
    report(0.2)
    est = StreamingKneeEstimator(cal, trial.sampling_rate_hz, fusion_params)
    if progress is None:
        angle_deg = est.batch(trial)
    else:  # packets give the same numbers as one batch, and let the caller see progress
        angle_deg = in_packets(est.step, trial, lambda f: report(0.2 + 0.75 * f), with_time=True)
    warnings: list[str] = []
    if cal.source == "motion":  # a calibration from the motion passed in
        from kneetrack.estimators.fusion.motion_calibration import finalize_motion_angle

        angle_deg, warnings = finalize_motion_angle(trial, angle_deg, cal)
    return EstimatorOutput(angle_deg, cal, est.health, list(warnings), checked=calibration, hinge_fit=fit)


def calibrated_from_motion(trial: Recording, fp: FusionParams, report: Progress, packets: bool = False,
                           ) -> tuple[np.ndarray, Calibration, dict[str, Any], list[str]]:
    """Calibration from the motion with one pass of the filters: they run in the sensor frames
    (where they need no calibration), the calibration uses their verticals, and the angle is
    the calibrated verticals' (the same as filtering again with the calibration, half the work).
    ``packets``: filter in about 20 packets, reporting progress after each (the same numbers).
    The angle (deg), the calibration, the filters' health and the warnings."""
    from kneetrack.estimators.fusion import StreamingKneeEstimator
    from kneetrack.estimators.fusion.motion_calibration import (
        block_average,
        calibrate_from_motion,
        finalize_motion_angle,
        standing_bias,
    )
    from kneetrack.estimators.fusion.verticals import SensorVerticals

    coarse = block_average(trial)
    _, bias1, bias2 = standing_bias(coarse)
    filters = SensorVerticals(trial.sampling_rate_hz, fp, bias1, bias2, bias_from_standing=True)
    parts = in_packets(filters.step, trial, lambda f: report(0.75 * f), n_packets=20 if packets else 1,
                       with_time=True)
    g1, g2 = (parts if isinstance(parts, tuple) else
              (np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])))
    k = max(1, int(round(trial.sampling_rate_hz / coarse.sampling_rate_hz)))
    at_blocks = (filters.thigh.to_sensor(g1[k // 2::k][: len(coarse)]),
                 filters.shank.to_sensor(g2[k // 2::k][: len(coarse)]))  # the block centres
    cal = calibrate_from_motion(trial, verticals=at_blocks, coarse=coarse)
    report(0.9)
    est = StreamingKneeEstimator(cal, trial.sampling_rate_hz, fp, filters=filters)
    angle_deg = est.angles(g1, g2, trial.thigh_acc_m_s2, trial.shank_acc_m_s2)
    angle_deg, more = finalize_motion_angle(trial, angle_deg, cal)
    return angle_deg, cal, est.health, list(cal.warnings or ()) + more


def refined_axes(trial: Recording, cal: Calibration, params: dict[str, Any]) -> tuple[Calibration, Any]:
    """A still + AA calibration with its flexion axes refined by the trial's own hinge fit
    (``axis_refinement``; off with ``params["refine_axes"] = False``, and for still/AA recordings),
    and the fit (None: the trial had none; NOT_FITTED: not made), which the plausibility checks
    compare with the calibration."""
    if cal.source == "motion" or not params.get("refine_axes", True) or not params.get("knee_motion_expected", True):
        return cal, NOT_FITTED
    from kneetrack.estimators.fusion.axis_refinement import refined_calibration, trial_hinge_fit

    fit = trial_hinge_fit(trial, cal)
    return refined_calibration(cal, fit), fit


register(FusionEstimator())
