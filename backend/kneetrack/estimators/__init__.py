"""The knee-angle estimators: ``fusion`` (the default) and ``paper`` (Jakob et al. 2013).

Each follows one protocol (``base.Estimator``: name, label, parameters dataclass, whether it
needs a calibration, ``run``) and declares itself to the registry (``registry``), which the
pipeline, the command line, the service and the dashboard read their choices from.
"""

from kneetrack.estimators.base import NOT_FITTED, Estimator, EstimatorOutput
from kneetrack.estimators.registry import choices_text, default, get, names, register, registered

__all__ = ["NOT_FITTED", "Estimator", "EstimatorOutput", "choices_text", "default", "get", "names", "register",
           "registered"]
