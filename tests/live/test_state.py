"""A live session's state is one value that saves to its directory and loads back (so another
process can reopen the session); the file keeps the keys and words it always had."""

from __future__ import annotations

import json

from kneetrack.service.live.state import CalibrationStatus, LiveState
from kneetrack.service.live.store import StreamStore
from kneetrack.vocab import Phase

KEYS = ["meta", "phase", "calibration", "calibration_status", "recording_ids", "segment_index", "gaps",
        "windows", "last_seq", "rejected", "message", "live_from_sample"]


def _state() -> LiveState:
    return LiveState(
        meta={"sample_rate_hz": 500.0, "side": "left", "sample_timing": "at_time_stamps",
              "units": {"acc": "m/s^2", "gyr": "rad/s"}, "devices": {}, "gateway": "test"},
        phase=Phase.READY, calibration={"quality": {"source": "still+aa"}, "side": "left"},
        calibration_status=CalibrationStatus.ACCEPTED, recording_ids=[4, None], segment_index=2,
        gaps=[{"first_missing_seq": 3, "last_missing_seq": 4}], windows={"still": [0.0, 10.0], "aa": [10.5, 30.5]},
        last_seq=41, rejected=1, message="Calibration accepted.", live_from_sample=1200)


def test_round_trip_through_a_dict_and_json():
    st = _state()
    d = st.to_dict()
    assert list(d) == KEYS
    assert d["phase"] == "ready" and type(d["phase"]) is str and d["calibration_status"] == "accepted"
    back = LiveState.from_dict(json.loads(json.dumps(d)))
    assert back == st and back.phase is Phase.READY and back.calibration_status is CalibrationStatus.ACCEPTED


def test_save_then_load_from_the_session_directory(tmp_path):
    st = _state()
    store = StreamStore(tmp_path)
    st.save(store)
    store.flush_state()
    assert json.loads((tmp_path / "state.json").read_text())["phase"] == "ready"
    assert LiveState.load(StreamStore(tmp_path)) == st


def test_an_empty_directory_is_a_new_session(tmp_path):
    st = LiveState.load(StreamStore(tmp_path))
    assert st == LiveState() and st.phase is Phase.IDLE and st.calibration_status is CalibrationStatus.NONE


def test_a_state_file_of_before_loads(tmp_path):
    # written by the session before it had a LiveState (same keys, plain words)
    (tmp_path / "state.json").write_text(json.dumps({
        "meta": None, "phase": "stopped", "calibration": None, "calibration_status": "none", "recording_ids": [7],
        "segment_index": 1, "gaps": [], "windows": {}, "last_seq": 9, "rejected": 0, "message": "Recording stored.",
        "live_from_sample": 0}))
    st = LiveState.load(StreamStore(tmp_path))
    assert st.phase is Phase.STOPPED and st.recording_ids == [7] and st.last_seq == 9
    assert json.loads((tmp_path / "state.json").read_text()) == st.to_dict()
