"""The parameters of the paper's EKF (their own module: reading them does not compile the filter)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PaperEkfParams:
    """The three parameters of the paper (section 4: s_a = 100, s_w = 1100, r = 1000)."""

    sigma_u_acc: float = 100.0
    sigma_u_gyr: float = 1100.0
    r: float = 1000.0
    p0: float = 1000.0  # initial variance of the a and w states (the paper gives none)
