"""The live service's compiled fusion step (CompiledKneeEstimator, issue 24) gives the angles,
health flags and state of the numpy estimator it replaces on the live path
(StreamingKneeEstimator, kept as the reference and for offline processing): on a simulated run
at 1 kHz and on a real recording (tests/data), in live packets with their times, with a hole in
the stream, with a start at rest and in motion, and in one piece."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from kneetrack.estimators.fusion import StreamingKneeEstimator
from kneetrack.estimators.fusion.compiled import CompiledKneeEstimator

DATA = Path(__file__).parent / "data"
PACKET = 20  # samples per live packet (20 ms at 1 kHz)
TOL_DEG = 1e-9


def _simulated():
    from kneetrack.calibration import calibrate
    from kneetrack.simulate import simulate_continuous

    trial = simulate_continuous(seed=3, motions=("running",), sampling_rate_hz=1000.0, motion_s=8.0)
    seg = {label: (t0, t1) for label, t0, t1 in trial.segments}
    rec = trial.recording
    cal = calibrate(rec.slice_time(0.0, seg["still"][1]), rec.slice_time(seg["still"][1], seg["aa"][1] + 0.5))
    return cal, rec


def _real():
    from kneetrack.io.loaders import read_recording
    from kneetrack.pipeline import process

    d = DATA / "scikit_kinematics_walking"
    rec, _ = read_recording(thigh=d / "walking_xsens_upperLeg.txt", shank=d / "walking_xsens_lowerLeg.txt")
    return process(rec).calibration, rec


def _run(cls, cal, rec, packet: int | None, *, start: int = 0, drop: slice | None = None):
    """(angles, flags, health, state) of ``cls`` over ``rec`` from sample ``start`` on, in packets
    of ``packet`` samples with their times (None: in one piece); ``drop``: samples that never
    arrived (a hole in the stream)."""
    keep = np.ones(len(rec), bool)
    keep[:start] = False
    if drop is not None:
        keep[drop] = False
    cols = [np.ascontiguousarray(a[keep]) for a in (rec.thigh_acc_m_s2, rec.thigh_gyr_rad_s, rec.shank_acc_m_s2,
                                                     rec.shank_gyr_rad_s, rec.t_s)]
    est = cls(cal, rec.sampling_rate_hz)
    n = len(cols[0])
    step = packet or n
    deg, flags = [], []
    for a in range(0, n, step):
        deg.append(est.step(*(c[a:a + step] for c in cols[:4]), t_s=cols[4][a:a + step]))
        flags.append(est.last_flags)
    flags = {k: np.concatenate([f[k] for f in flags]) for k in flags[0]}
    return np.concatenate(deg), flags, est.health, est.get_state()


def _assert_same(new, old):
    (d_new, f_new, h_new, s_new), (d_old, f_old, h_old, s_old) = new, old
    assert np.isfinite(d_old).all() and np.ptp(d_old) > 20.0  # a moving knee, not a constant
    assert d_new.shape == d_old.shape
    assert float(np.max(np.abs(d_new - d_old))) < TOL_DEG
    assert f_new.keys() == f_old.keys()
    for k in f_old:
        assert f_new[k].dtype == bool and np.array_equal(f_new[k], f_old[k]), k
    assert h_new == h_old
    for seg in ("thigh", "shank"):
        a, b = s_new["filters"][seg], s_old["filters"][seg]
        assert a["n_samples"] == b["n_samples"] and a["rest_end"] == b["rest_end"]
        np.testing.assert_array_equal(a["prev_gyr"], b["prev_gyr"])
        for key, value in b["vqf"].items():
            np.testing.assert_allclose(a["vqf"][key], value, rtol=0, atol=1e-12, err_msg=key)


@pytest.mark.parametrize("recording", [_simulated, _real], ids=["simulated-1kHz", "real-xsens-walk"])
@pytest.mark.parametrize("packet", [PACKET, 7, None], ids=["20-sample-packets", "7-sample-packets", "one-piece"])
def test_compiled_step_gives_the_numbers_of_the_numpy_estimator(recording, packet):
    cal, rec = recording()
    _assert_same(_run(CompiledKneeEstimator, cal, rec, packet), _run(StreamingKneeEstimator, cal, rec, packet))


@pytest.mark.parametrize("recording", [_simulated, _real], ids=["simulated-1kHz", "real-xsens-walk"])
def test_compiled_step_across_a_hole_and_from_a_moving_start(recording):
    """Samples that never arrived (a hole the filters bridge by the interval's length), and a
    stream that starts mid-motion (no averaging rest; the bias hold and its switch)."""
    cal, rec = recording()
    start = len(rec) // 2
    hole = slice(start + 1003, start + 1040)  # 37 samples lost
    new = _run(CompiledKneeEstimator, cal, rec, PACKET, start=start, drop=hole)
    old = _run(StreamingKneeEstimator, cal, rec, PACKET, start=start, drop=hole)
    _assert_same(new, old)
    # the hole changed the angles (it is bridged, not ignored) and both paths saw it
    gapless = _run(StreamingKneeEstimator, cal, rec, PACKET, start=start)[0]
    assert float(np.max(np.abs(np.delete(gapless, np.arange(hole.start, hole.stop) - start) - old[0]))) > 1e-6


def test_compiled_step_packet_by_packet_equals_one_piece():
    """The stream = batch guarantee of the live path: any packet split gives the same bits."""
    cal, rec = _simulated()
    packets = _run(CompiledKneeEstimator, cal, rec, PACKET)[0]
    odd = _run(CompiledKneeEstimator, cal, rec, 13)[0]
    whole = _run(CompiledKneeEstimator, cal, rec, None)[0]
    assert np.array_equal(packets, whole) and np.array_equal(odd, whole)



def test_every_kind_of_packet_runs_on_the_kernels_compiled_at_import():
    """Writable C arrays, strided views of the stored rows and read-only views of a decoded
    binary frame all run on the one signature per kernel compiled at import (nothing compiles
    on the event loop at a session's first packet), with the same angles."""
    from kneetrack.estimators.fusion import packet_kernels as K

    cal, rec = _simulated()
    rows = np.column_stack([rec.t_s, rec.thigh_acc_m_s2, rec.thigh_gyr_rad_s, rec.shank_acc_m_s2,
                            rec.shank_gyr_rad_s])[:4000]
    frozen = np.frombuffer(rows.tobytes(), dtype=np.float64).reshape(rows.shape)  # read-only, like a frame
    assert not frozen.flags.writeable
    out = []
    contiguous = [np.ascontiguousarray(rows[:, c]) for c in (slice(1, 4), slice(4, 7), slice(7, 10), slice(10, 13), 0)]
    for r in (rows, frozen):
        est = CompiledKneeEstimator(cal, rec.sampling_rate_hz)
        parts = [est.step(r[a:a + PACKET, 1:4], r[a:a + PACKET, 4:7], r[a:a + PACKET, 7:10], r[a:a + PACKET, 10:13],
                          t_s=r[a:a + PACKET, 0]) for a in range(0, len(r), PACKET)]
        out.append(np.concatenate(parts))
    est = CompiledKneeEstimator(cal, rec.sampling_rate_hz)
    out.append(np.concatenate([est.step(*(c[a:a + PACKET] for c in contiguous[:4]), t_s=contiguous[4][a:a + PACKET])
                               for a in range(0, len(rows), PACKET)]))
    assert rows.flags.writeable and all(c.flags.writeable for c in contiguous)  # the caller's arrays are left as they were
    assert np.array_equal(out[0], out[1]) and np.array_equal(out[0], out[2])
    for kernel in (K.interval_spans_kernel, K.levelled_inputs_kernel, K.angles_kernel):
        assert len(kernel.signatures) == 1
