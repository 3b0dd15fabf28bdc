"""What every knee-angle estimator is: the ``Estimator`` protocol and what its ``run`` returns.

An estimator is one object, registered once (``kneetrack.estimators.registry``), that
``pipeline.process``, the command line, the service's schemas and routes and the dashboard
(``GET /api/methods``) all read: its ``name`` is what the user types (``--method paper``),
its ``label`` what the dashboard shows. ``run`` gets a trial, the calibration to use (None
only when ``needs_calibration`` is False: the estimator then calibrates itself from the
motion) and the pipeline's parameters, and returns the angle of every sample.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, is_dataclass
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:  # annotations only: the package imports nothing of the core when it loads
    from kneetrack.calibration import Calibration
    from kneetrack.recording import Recording

Progress = Callable[[float], None]  # the fraction done, 0 to 1


class NotFitted:
    """The trial's hinge fit was not made by the estimator (the checks make it if they need it)."""

    def __repr__(self) -> str:
        return "NOT_FITTED"


NOT_FITTED = NotFitted()


@dataclass(frozen=True)
class EstimatorOutput:
    """What ``Estimator.run`` returns.

    angle_deg: (N,) knee flexion (deg, positive in flexion), one per sample of the trial.
    calibration: the calibration the angle was computed with (the one from the motion when the
        estimator made it).
    health: the estimator's own report (JSON-safe values); ``converging_s`` > 0 says the filters
        started on a moving athlete and settled over that many seconds.
    warnings: what the user should know about this run, in the user's words.
    checked: the calibration the plausibility checks judge, when not ``calibration`` (e.g. the
        still + AA one before the estimator refined its axes).
    hinge_fit: the trial's own hinge fit, if the estimator made one (None: the trial had none),
        so the checks do not fit it again.
    """

    angle_deg: np.ndarray
    calibration: Calibration
    health: dict[str, Any] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    checked: Calibration | None = None
    hinge_fit: Calibration | None | NotFitted = NOT_FITTED


@runtime_checkable
class Estimator(Protocol):
    """One knee-angle method.

    name: the method's name as the user types it (``--method``, the ``method`` JSON field).
    label: how the dashboard names it.
    params_type: a dataclass of the estimator's own parameters (all with defaults); the pipeline's
        ``params[name]`` is one of them or a dict of its fields.
    needs_calibration: True if ``run`` needs a still + AA calibration (given, or found inside a
        continuous recording); False if it calibrates itself from the motion when given none.
    out_of_range_hint: why this estimator's angle can leave the range of a knee, and what to do
        (the end of the plausibility check's warning).
    """

    name: str
    label: str
    params_type: type
    needs_calibration: bool
    out_of_range_hint: str

    def run(self, trial: Recording, calibration: Calibration | None, params: dict[str, Any],
            progress: Progress | None = None) -> EstimatorOutput:
        """The knee angle of every sample of ``trial``. ``params``: the pipeline's parameters (this
        estimator's own under ``params[name]``; shared ones such as ``knee_motion_expected``);
        ``progress``: called with the fraction done, or None when nobody watches (the estimator
        may then run in one batch)."""
        ...


def own_params(estimator: Estimator, params: dict[str, Any] | None) -> Any:
    """The estimator's parameters dataclass from the pipeline's ``params[estimator.name]``
    (the dataclass itself, a dict of its fields, or nothing: the defaults)."""
    value = (params or {}).get(estimator.name)
    if isinstance(value, estimator.params_type):
        return value
    return estimator.params_type(**(value or {}))


def check_estimator(estimator: Any) -> None:
    """Raise TypeError if ``estimator`` does not have what the protocol asks for."""
    if not isinstance(estimator, Estimator):
        raise TypeError(f"{estimator!r} is not an Estimator: it needs name, label, params_type, "
                        "needs_calibration, out_of_range_hint and run().")
    if not (isinstance(estimator.name, str) and estimator.name == estimator.name.strip().lower() and estimator.name):
        raise TypeError(f"an estimator's name is a lower-case word, got {estimator.name!r}")
    if not (isinstance(estimator.params_type, type) and is_dataclass(estimator.params_type)):
        raise TypeError(f"the {estimator.name} estimator's params_type must be a dataclass")


def in_packets(step: Callable[..., Any], rec: Recording, report: Progress, n_packets: int = 20,
               with_time: bool = False) -> Any:
    """``step(thigh_acc, thigh_gyr, shank_acc, shank_gyr)`` over the recording in about
    ``n_packets`` packets (of at least 10 000 samples), reporting progress. One packet (a short
    recording, or ``n_packets=1``): its result as it is; else the list of results, or their
    concatenation when they are arrays."""
    size = max(10_000, -(-len(rec) // n_packets))
    arrays = (rec.thigh_acc_m_s2, rec.thigh_gyr_rad_s, rec.shank_acc_m_s2, rec.shank_gyr_rad_s)
    if size >= len(rec):
        out = step(*arrays, t_s=rec.t_s) if with_time else step(*arrays)
        report(1.0)
        return out
    out = []
    for start in range(0, len(rec), size):
        part = (a[start:start + size] for a in arrays)
        out.append(step(*part, t_s=rec.t_s[start:start + size]) if with_time else step(*part))
        report(min(1.0, (start + size) / len(rec)))
    return np.concatenate(out) if isinstance(out[0], np.ndarray) else out
