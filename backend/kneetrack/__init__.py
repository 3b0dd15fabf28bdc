"""kneetrack: knee flexion/extension angle from a thigh and a shank IMU.

The algorithm modules (``calibration``, ``knee_angle``, ``estimators``,
``evaluation``, ``simulate``) are pure numpy/numba and do no I/O; readers and
writers live in ``kneetrack.io``; the CLI and the web service sit on top.
"""

from kneetrack.errors import CalibrationError, InputError, KneetrackError
from kneetrack.recording import Recording

__all__ = ["Recording", "KneetrackError", "InputError", "CalibrationError"]
__version__ = "0.1.0"
