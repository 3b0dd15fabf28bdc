"""The recorder: what a live session leaves behind as recordings of its session. At stop, the
stream since the last stop becomes a native CSV (both knees: the native bilateral CSV; interval
means moved to their time stamps),
the raw stream is archived beside it and the service's ``store_recording`` hook makes it a
recording; on accept, the still and AA windows become recordings too. File work runs in a
worker thread."""

from __future__ import annotations

import asyncio
import logging
from typing import TYPE_CHECKING

from kneetrack.io.timing import INTERVAL_MEAN
from kneetrack.service.live import protocol as P
from kneetrack.service.live.store import rows_to_recording
from kneetrack.vocab import Role

if TYPE_CHECKING:
    from kneetrack.service.live.session import LiveSession

log = logging.getLogger(__name__)


def write_rows_csv(rows, path, side: str, bilateral: bool) -> None:
    """Stored rows as a native CSV: the one-leg file, or for both knees the native bilateral CSV
    (``t, left_thigh_acc_x, ..., right_shank_gyr_z``: kneetrack.io.bilateral)."""
    if bilateral:
        from kneetrack.io.bilateral import write_bilateral_csv
        from kneetrack.service.live.legs import rows_to_bilateral

        write_bilateral_csv(rows_to_bilateral(rows), path)
    else:
        from kneetrack.io.native_csv import write_native_csv

        write_native_csv(rows_to_recording(rows, side), path)


def calibration_window(windows: dict, role: str) -> tuple[float, float]:
    """The stream time of the still (or AA) recording; both knees: one AA recording holds the left
    leg's AA and then the right's (kneetrack.bilateral.leg_aa_windows finds each)."""
    if role == Role.AA.value and "aa_left" in windows:
        return windows["aa_left"][0], windows["aa_right"][1]
    return tuple(windows[role])


class Recorder:
    """Stores a session's stream and calibration windows through its hooks."""

    def __init__(self, sess: LiveSession):
        self.sess = sess

    async def store_stream(self) -> int | None:
        """The stream since the last stop as a trial recording (-> its id, or None without a service)."""
        sess, state = self.sess, self.sess.state
        k = state.segment_index
        state.segment_index += 1
        meta = {"source": "live", "live_session_id": sess.session_id, "segment": k, "gaps": state.gaps,
                "stream": state.meta, "windows": state.windows}
        if sess.sample_timing == INTERVAL_MEAN:
            meta["values"] = ("acc and gyr moved from the gateway's interval means to their time stamps "
                              f"(raw stream: stream-{k:03d}.bin)")

        def work():
            rows = sess.at_time_stamps(sess.store.read_rows())
            csv_path = sess.store.directory / f"live-{k:03d}.csv"
            write_rows_csv(rows, csv_path, sess.side, sess.bilateral)
            sess.store.archive(f"stream-{k:03d}.bin")
            return sess.hooks.store_recording(sess.session_id, csv_path, role=Role.TRIAL.value, motion="live",
                                              meta=P.json_safe(meta))

        rec_id = await asyncio.to_thread(work)
        state.gaps, state.windows = [], {}
        return rec_id

    async def store_calibration_windows(self) -> None:
        """On accept, the still and AA slices also become recordings of the session."""
        sess = self.sess

        def work():
            ids = {}
            for role in (Role.STILL.value, Role.AA.value):
                t0, t1 = calibration_window(sess.state.windows, role)
                path = sess.store.directory / f"{role}-{sess.state.segment_index:03d}.csv"
                write_rows_csv(sess.at_time_stamps(sess.rows_between(t0, t1)), path, sess.side, sess.bilateral)
                ids[role] = sess.hooks.store_recording(sess.session_id, path, role=role, motion=role,
                                                       meta={"source": "live", "window_s": [t0, t1]})
            return ids

        try:
            await asyncio.to_thread(work)
        except Exception:
            log.exception("storing the calibration recordings failed")
