"""The product's default estimator (``--method fusion``): causal, streamable, drift-free.

See docs/method.md. In short: each segment's inclination comes from a 6-D (gyro +
accelerometer) orientation filter with gyro-bias estimation (VQF, Laidig & Seel 2023, the
maintained compiled implementation); the knee is treated as a hinge, and for a hinge the
flexion angle follows exactly from the two inclinations alone: with x the common flexion
axis, the vertical seen from the shank is the vertical seen from the thigh turned by the
flexion angle about x. No heading, no integration of the relative rate, hence no drift.
"""

from kneetrack.estimators.fusion.estimator import StreamingKneeEstimator
from kneetrack.estimators.fusion.params import FusionParams

__all__ = ["FusionParams", "StreamingKneeEstimator"]
