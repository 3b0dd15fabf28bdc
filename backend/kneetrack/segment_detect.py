"""Find the calibration motions inside one long recording (``--calibration auto``).

* Still standing: both sensors quiet (low short-time variability of the gyroscope
  and of |acc|, |acc| close to gravity) for at least ``min_still_s``.
* AA rotation (Jakob et al. 2013): a straight-leg lateral lift. Thigh and shank
  then move as one rigid body about one horizontal axis, so in every window
  - both gyroscopes show motion,
  - their norms agree (no knee flexion between them),
  - a constant rotation maps the thigh's angular rate onto the shank's (rigid coupling),
  - each gyroscope turns about one dominant axis,
  - that axis is horizontal (perpendicular to gravity, from the accelerometer).
  The AA segment is the longest run of such windows, trimmed to the motion's onset
  and offset; the still segment is the longest quiet stretch before it.

Core module: arrays in, dict out, no I/O."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from kneetrack.errors import CalibrationError, InputError
from kneetrack.recording import GRAVITY_M_S2, Recording

_WORK_RATE_HZ = 100.0


@dataclass(frozen=True)
class DetectParams:
    """Thresholds of the detector (defaults suit 60-1000 Hz body-worn IMUs)."""

    still_window_s: float = 1.0
    still_gyr_std_rad_s: float = 0.06  # short-time std of the gyroscope vector (noise + sway)
    still_acc_std_m_s2: float = 0.25  # short-time std of |acc|
    still_acc_norm_tol_m_s2: float = 1.0  # | |acc| - g | allowed while still
    min_still_s: float = 2.0
    still_use_s: float = 10.0  # the still segment reported: the first 10 s of quiet standing (the paper's)
    aa_window_s: float = 2.0
    aa_step_s: float = 0.25
    aa_min_rate_rad_s: float = 0.15  # mean |gyr| of each sensor in a window
    aa_max_norm_mismatch: float = 0.3  # mean | |w_t| - |w_s| | / mean |w|
    aa_max_coupling_residual: float = 0.35  # rigid-coupling fit residual / rms |w_s|
    aa_min_axis_fraction: float = 0.75  # energy on the dominant rotation axis
    aa_max_axis_vertical_cos: float = 0.6  # |cos| between rotation axis and gravity
    aa_min_s: float = 4.0
    aa_min_amplitude_deg: float = 8.0
    activity_rad_s: float = 0.08  # bias-corrected |gyr| above this = moving (AA onset/offset)


def find_calibration_segments(rec: Recording, params: DetectParams | None = None) -> dict:
    """Still-standing and AA-rotation time ranges in ``rec`` with their quality.

    Returns ``{"still": (t0_s, t1_s), "aa": (t0_s, t1_s), "quality": {"still": {...}, "aa": {...}},
    "params": {...}}``. Raises CalibrationError (with ``quality``) if either is missing.
    """
    p = params or DetectParams()
    t, ga, gb, aa, ab = _resample(rec)
    quiet = _quiet_mask(t, (ga, gb), (aa, ab), p)
    bias = [_bias(g, quiet) for g in (ga, gb)]
    ga_c, gb_c = ga - bias[0], gb - bias[1]
    aa_run, aa_windows = _find_aa(t, ga_c, gb_c, aa, ab, p)
    still = None
    if aa_run is not None:
        aa_range = _trim_to_activity(t, ga_c, gb_c, aa_run, p)
        still = _longest_run(t, quiet, end_before=aa_range[0] - 0.2, min_s=p.min_still_s)
    else:
        aa_range = None
        still = _longest_run(t, quiet, min_s=p.min_still_s)
    quality: dict = {"still": None, "aa": None, "aa_windows_passed": aa_windows}
    if still is not None:
        quality["quiet_standing"] = (float(still[0]), float(still[1]))
        still = (still[0], min(still[1], still[0] + p.still_use_s))
        quality["still"] = _still_quality(t, (ga, gb), (aa, ab), still)
    if aa_range is not None:
        quality["aa"] = _aa_quality(t, ga_c, gb_c, aa, ab, aa_range)
    if aa_range is None:
        found = (f"still standing was found at {still[0]:.1f}-{still[1]:.1f} s, but "
                 if still is not None else "")
        raise CalibrationError(
            f"{found}no AA-rotation segment was found (a straight-leg sideways lift of the measured leg, thigh and "
            f"shank turning together about one horizontal axis, for at least {p.aa_min_s:g} s). Record the AA "
            "motion (e.g. 3-5 slow sideways leg lifts), or give its time range with --aa-range C:D, or pass separate "
            "calibration files with --aa.",
            quality=_json_quality(quality),
        )
    if still is None:
        raise CalibrationError(
            f"an AA-rotation segment was found at {aa_range[0]:.1f}-{aa_range[1]:.1f} s, but no still standing of at "
            f"least {p.min_still_s:g} s before it. Stand still for ~5-10 s before the AA motion, or give the range "
            "with --still-range A:B.",
            quality=_json_quality(quality),
        )
    return {
        "still": (float(still[0]), float(still[1])),
        "aa": (float(aa_range[0]), float(aa_range[1])),
        "quality": _json_quality(quality),
        "params": asdict(p),
    }


def resolve_calibration_segments(
    rec: Recording, *, still_range: tuple[float, float] | None = None, aa_range: tuple[float, float] | None = None,
    params: DetectParams | None = None,
) -> tuple[Recording, Recording, dict]:
    """Still and AA recordings cut from ``rec``: given ranges are used as they are (checked to lie in
    the recording), missing ones are found by :func:`find_calibration_segments`."""
    info: dict = {"still_source": "given" if still_range else "auto", "aa_source": "given" if aa_range else "auto"}
    for name, rng in (("--still-range", still_range), ("--aa-range", aa_range)):
        if rng is not None:
            a, b = rng
            if not (b > a and a < rec.t_s[-1] and b > rec.t_s[0]):
                raise InputError(
                    f"{name} {a:g}:{b:g} s is outside the recording ({rec.t_s[0]:.2f}-{rec.t_s[-1]:.2f} s)."
                )
    if still_range is None or aa_range is None:
        found = find_calibration_segments(rec, params)
        info["detected"] = found
        still_range = still_range or found["still"]
        aa_range = aa_range or found["aa"]
    info["still"] = tuple(map(float, still_range))
    info["aa"] = tuple(map(float, aa_range))
    still_rec, aa_rec = rec.slice_time(*still_range), rec.slice_time(*aa_range)
    for name, r in (("still", still_rec), ("AA", aa_rec)):
        if len(r) < 2:
            raise InputError(f"the {name} range holds fewer than 2 samples.")
    return still_rec, aa_rec, info


# ------------------------------------------------------------------ signals
def _resample(rec: Recording):
    t = rec.t_s
    rate = rec.sampling_rate_hz
    if rate > 1.5 * _WORK_RATE_HZ:
        k = int(rate // _WORK_RATE_HZ)
        n = (len(t) // k) * k
        mean = lambda x: x[:n].reshape(-1, k, *x.shape[1:]).mean(axis=1)
        return (mean(t), mean(rec.thigh_gyr_rad_s), mean(rec.shank_gyr_rad_s), mean(rec.thigh_acc_m_s2),
                mean(rec.shank_acc_m_s2))
    return t, rec.thigh_gyr_rad_s, rec.shank_gyr_rad_s, rec.thigh_acc_m_s2, rec.shank_acc_m_s2


def _rolling_mean(x: np.ndarray, n: int) -> np.ndarray:
    """Centred moving average of (N,) or (N, k) ``x`` over ``n`` samples (edges use what is there)."""
    x2 = x.reshape(len(x), -1)
    c = np.vstack([np.zeros((1, x2.shape[1])), np.cumsum(x2, axis=0)])
    half = n // 2
    idx = np.arange(len(x))
    lo = np.clip(idx - half, 0, len(x))
    hi = np.clip(idx - half + n, 0, len(x))
    out = (c[hi] - c[lo]) / np.maximum(hi - lo, 1)[:, None]
    return out.reshape(x.shape)


def _rolling_std(x: np.ndarray, n: int) -> np.ndarray:
    m = _rolling_mean(x, n)
    m2 = _rolling_mean(x * x, n)
    var = np.maximum(m2 - m * m, 0.0)
    return np.sqrt(var.sum(axis=1)) if var.ndim == 2 else np.sqrt(var)


def _quiet_mask(t, gyrs, accs, p: DetectParams) -> np.ndarray:
    rate = 1.0 / np.median(np.diff(t))
    n = max(3, int(round(p.still_window_s * rate)))
    quiet = np.ones(len(t), dtype=bool)
    for g, a in zip(gyrs, accs):
        an = np.linalg.norm(a, axis=1)
        quiet &= _rolling_std(g, n) < p.still_gyr_std_rad_s
        quiet &= _rolling_std(an, n) < p.still_acc_std_m_s2
        quiet &= np.abs(_rolling_mean(an, n) - GRAVITY_M_S2) < p.still_acc_norm_tol_m_s2
    return quiet


def _bias(g: np.ndarray, quiet: np.ndarray) -> np.ndarray:
    return np.median(g[quiet], axis=0) if quiet.sum() > 10 else np.zeros(3)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) index pairs of the True runs of ``mask``."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def _longest_run(t, mask, *, end_before: float | None = None, min_s: float) -> tuple[float, float] | None:
    best = None
    for i0, i1 in _runs(mask):
        a, b = t[i0], t[i1 - 1]
        if end_before is not None:
            if a >= end_before:
                continue
            b = min(b, end_before)
        if b - a >= min_s and (best is None or b - a > best[1] - best[0]):
            best = (float(a), float(b))
    return best


# ------------------------------------------------------------------ AA
def _window_is_aa(ga, gb, aa, ab, p: DetectParams) -> bool:
    na, nb = np.linalg.norm(ga, axis=1), np.linalg.norm(gb, axis=1)
    if na.mean() < p.aa_min_rate_rad_s or nb.mean() < p.aa_min_rate_rad_s:
        return False
    if np.mean(np.abs(na - nb)) / (0.5 * (na.mean() + nb.mean())) > p.aa_max_norm_mismatch:
        return False
    if _coupling_residual(ga, gb) > p.aa_max_coupling_residual:
        return False
    for g, a in ((ga, aa), (gb, ab)):
        axis, frac = _dominant_axis(g)
        if frac < p.aa_min_axis_fraction:
            return False
        grav = a.mean(axis=0)
        grav = grav / (np.linalg.norm(grav) + 1e-12)
        if abs(float(axis @ grav)) > p.aa_max_axis_vertical_cos:
            return False
    return True


def _dominant_axis(g: np.ndarray) -> tuple[np.ndarray, float]:
    vals, vecs = np.linalg.eigh(g.T @ g)
    return vecs[:, -1], float(vals[-1] / max(vals.sum(), 1e-12))


def _coupling_residual(ga: np.ndarray, gb: np.ndarray) -> float:
    """Relative residual of the best rotation R with gb ~ ga R^T (Kabsch)."""
    u, _, vt = np.linalg.svd(ga.T @ gb)
    d = np.sign(np.linalg.det(u @ vt))
    r = (u @ np.diag([1.0, 1.0, d]) @ vt).T  # gb_i ~ R ga_i
    res = gb - ga @ r.T
    return float(np.sqrt(np.mean(np.sum(res**2, axis=1))) / (np.sqrt(np.mean(np.sum(gb**2, axis=1))) + 1e-12))


def _find_aa(t, ga, gb, aa, ab, p: DetectParams):
    rate = 1.0 / np.median(np.diff(t))
    w = max(4, int(round(p.aa_window_s * rate)))
    step = max(1, int(round(p.aa_step_s * rate)))
    starts = np.arange(0, max(len(t) - w, 0) + 1, step)
    ok = np.array([_window_is_aa(ga[s : s + w], gb[s : s + w], aa[s : s + w], ab[s : s + w], p) for s in starts])
    if not ok.any():
        return None, 0
    # close single-window holes (turning points of the lift)
    filled = ok.copy()
    filled[1:-1] |= ok[:-2] & ok[2:]
    best = None
    for i0, i1 in _runs(filled):
        a, b = t[starts[i0]], t[min(starts[i1 - 1] + w - 1, len(t) - 1)]
        if b - a >= p.aa_min_s and (best is None or b - a > best[1] - best[0]):
            best = (float(a), float(b))
    if best is not None and _rotation_amplitude_deg(t, ga, best) < p.aa_min_amplitude_deg:
        best = None
    return best, int(ok.sum())


def _trim_to_activity(t, ga, gb, run, p: DetectParams) -> tuple[float, float]:
    """Move the run's ends to the motion onset/offset (bias-corrected |gyr| crossing ``activity_rad_s``)."""
    rate = 1.0 / np.median(np.diff(t))
    act = _rolling_mean(np.maximum(np.linalg.norm(ga, axis=1), np.linalg.norm(gb, axis=1)), max(1, int(0.1 * rate)))
    moving = act > p.activity_rad_s
    a, b = run
    lo = np.flatnonzero(moving & (t >= a - 1.0) & (t <= b))
    hi = np.flatnonzero(moving & (t >= a) & (t <= b + 1.0))
    if len(lo) == 0 or len(hi) == 0:
        return run
    i0 = lo[0]
    # the run of motion containing the first active sample may start earlier than a - 1 s: follow it back
    while i0 > 0 and moving[i0 - 1]:
        i0 -= 1
    i1 = hi[-1]
    while i1 < len(t) - 1 and moving[i1 + 1]:
        i1 += 1
    return float(t[i0]), float(t[i1])


def _rotation_amplitude_deg(t, g, rng) -> float:
    m = (t >= rng[0]) & (t <= rng[1])
    axis, _ = _dominant_axis(g[m])
    rate = g[m] @ axis
    angle = np.cumsum(rate) * float(np.median(np.diff(t)))
    return float(np.degrees(angle.max() - angle.min()))


# ------------------------------------------------------------------ quality
def _still_quality(t, gyrs, accs, rng) -> dict:
    m = (t >= rng[0]) & (t <= rng[1])
    out = {"duration_s": float(rng[1] - rng[0])}
    for seg, g, a in zip(("thigh", "shank"), gyrs, accs):
        out[f"{seg}_gyr_std_rad_s"] = float(np.sqrt(np.sum(np.var(g[m], axis=0))))
        out[f"{seg}_acc_norm_m_s2"] = float(np.mean(np.linalg.norm(a[m], axis=1)))
        out[f"{seg}_acc_norm_std_m_s2"] = float(np.std(np.linalg.norm(a[m], axis=1)))
    return out


def _aa_quality(t, ga, gb, aa, ab, rng) -> dict:
    m = (t >= rng[0]) & (t <= rng[1])
    na, nb = np.linalg.norm(ga[m], axis=1), np.linalg.norm(gb[m], axis=1)
    moving = (na > 0.15) & (nb > 0.15)
    out = {"duration_s": float(rng[1] - rng[0]),
           "amplitude_deg": _rotation_amplitude_deg(t, ga, rng),
           "norm_mismatch": float(np.mean(np.abs(na - nb)[moving]) / max(np.mean(0.5 * (na + nb)[moving]), 1e-9))
           if moving.any() else None,
           "coupling_residual": _coupling_residual(ga[m], gb[m])}
    for seg, g, a in (("thigh", ga, aa), ("shank", gb, ab)):
        axis, frac = _dominant_axis(g[m])
        grav = a[m].mean(axis=0)
        out[f"{seg}_axis_fraction"] = frac
        out[f"{seg}_axis_vertical_cos"] = float(abs(axis @ grav) / (np.linalg.norm(grav) + 1e-12))
    rate_axis = ga[m] @ _dominant_axis(ga[m])[0]
    out["n_lifts"] = int(np.sum(np.diff(np.sign(rate_axis[np.abs(rate_axis) > 0.1])) != 0) // 2 + 1) \
        if np.any(np.abs(rate_axis) > 0.1) else 0
    return out


def _json_quality(q: dict) -> dict:
    def conv(x):
        if isinstance(x, dict):
            return {k: conv(v) for k, v in x.items()}
        if isinstance(x, (tuple, list)):
            return [conv(v) for v in x]
        if isinstance(x, (np.floating, np.integer)):
            return x.item()
        return x
    return conv(q)
