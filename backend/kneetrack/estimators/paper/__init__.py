"""The paper's method (Jakob et al. 2013): functional calibration, one EKF per segment, eq. 15."""
