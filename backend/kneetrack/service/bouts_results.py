"""A recording's bouts beside its result: what the job found, the coach's corrections, and the
bouts with the corrections applied (the statistics recomputed from the kept signals, so nothing
is read from the raw files or computed again by the estimator).

Files, under the recording's folder (docs/service.md, "Files"):
* ``results/bout_signals.npz``: the signals the statistics need (kneetrack.bouts.signals, float64);
* ``results/bouts_auto.json``: the spans the detector found (rewritten by each processing);
* ``corrections/bouts.json``: the coach's corrections (kneetrack.bouts.edit), outside ``results/``
  so that no processing touches them: they survive every reprocessing and apply to its new spans;
* ``results/bouts.json``: the bouts as shown, with the corrections applied (and, when the
  recording's strides come from its bouts, ``results/strides.json`` follows them).

Corrections are a JSON file, not a table: they belong to one recording's result like its other
result files, go with it when it is deleted, need no migration, and every reader (Progress, the
export) reads the applied ``bouts.json``, never the corrections themselves.
"""

from __future__ import annotations

import json
import threading
from pathlib import Path
from typing import Any

import numpy as np

from kneetrack import bouts
from kneetrack.bouts import edit
from kneetrack.bouts.detect import Span
from kneetrack.errors import InputError
from kneetrack.service.storage import FileStore, write_atomic

SIGNALS, AUTO, FINAL = FileStore.BOUT_SIGNALS, FileStore.BOUTS_AUTO, FileStore.BOUTS
_LOCK = threading.Lock()  # one correction at a time in this process (read, change, write)


def _json(path: Path) -> Any:
    return json.loads(path.read_text()) if path.exists() else None


def _write_json(path: Path, obj: Any) -> None:
    write_atomic(path, lambda tmp: tmp.write_text(json.dumps(obj)))


def corrections_path(store: FileStore, recording_id: int) -> Path:
    return store.bout_corrections_path(recording_id)


def load_corrections(store: FileStore, recording_id: int) -> dict[str, Any]:
    return _json(corrections_path(store, recording_id)) or edit.empty()


def save_detection(store: FileStore, recording_id: int, signals: np.ndarray | None, spans: list[dict] | None) -> None:
    """What a job found (None: a recording with no bouts, e.g. a calibration recording)."""
    res = store.results_dir(recording_id)
    if signals is None or spans is None:
        for name in (SIGNALS, AUTO, FINAL):
            (res / name).unlink(missing_ok=True)
        return
    signals = np.asarray(signals, np.float64)
    # float64 as computed: the bouts' statistics equal to the last digit what the job computed from them
    write_atomic(res / SIGNALS, lambda tmp: np.savez(tmp, t_s=signals[0], series=signals[1:]), ".npz")
    _write_json(res / AUTO, spans)


def refresh(store: FileStore, recording_id: int) -> dict[str, Any] | None:
    """Apply the corrections to the detected spans, recompute each bout and write bouts.json
    (and strides.json when it comes from the bouts). None when the recording has no bouts."""
    res = store.results_dir(recording_id)
    spans = _json(res / AUTO)
    if spans is None or not (res / SIGNALS).exists():
        return None
    with np.load(res / SIGNALS) as data:
        sig = bouts.BoutSignals.from_array(np.vstack([data["t_s"], data["series"].astype(np.float64)]))
    corrections = load_corrections(store, recording_id)
    final, skipped = edit.apply_corrections([Span(**s) for s in spans], corrections)
    found = bouts.analyse_spans(sig, final)
    out = {"bouts": found, "pooled": bouts.pool(found), "corrections": corrections, "skipped": skipped,
           "t_first_s": float(sig.t_s[0]), "t_last_s": float(sig.t_s[-1])}
    _write_json(res / FINAL, out)
    previous = store.load_strides(recording_id) or {}
    if previous.get("from_bouts"):
        store.save_strides(recording_id, bouts.stats.as_strides(found))
    return out


def load(store: FileStore, recording_id: int) -> dict[str, Any] | None:
    return _json(store.results_dir(recording_id) / FINAL)


def public(recording_id: int, data: dict[str, Any] | None) -> dict[str, Any]:
    """The API's answer: bouts with their strides and mean +- SD cycle (the single curves left out)."""
    if data is None:
        return {"recording_id": recording_id, "bouts": [], "pooled": {}, "corrections": edit.empty(), "skipped": [],
                "t_first_s": None, "t_last_s": None}

    def slim(cycle: dict | None) -> dict | None:
        return None if cycle is None else {k: v for k, v in cycle.items() if k != "curves_deg"}

    return {"recording_id": recording_id,
            "bouts": [{**b, "cycle": slim(b.get("cycle"))} for b in data["bouts"]],
            "pooled": {k: {**p, "cycle": slim(p.get("cycle"))} for k, p in data["pooled"].items()},
            "corrections": data["corrections"], "skipped": data.get("skipped", []),
            "t_first_s": data.get("t_first_s"), "t_last_s": data.get("t_last_s")}


def session_pooled(store: FileStore, recordings: list[Any]) -> dict[str, Any]:
    """The bouts of one activity pooled across a session's processed recordings: activity ->
    {activity, n_bouts, duration_s, cycle_kind, n_cycles, summary, cycle (mean +- SD), recordings: [ids]}."""
    found: list[dict[str, Any]] = []
    used: dict[str, list[int]] = {}
    for rec in recordings:
        data = load(store, rec.id)
        for b in (data or {}).get("bouts", []):
            found.append(b)
            ids = used.setdefault(b["activity"], [])
            if rec.id not in ids:
                ids.append(rec.id)
    pooled = bouts.pool(found)
    return {k: {**p, "cycle": None if p["cycle"] is None else {c: v for c, v in p["cycle"].items() if c != "curves_deg"},
                "recordings": used[k]} for k, p in pooled.items()}


def correct(store: FileStore, recording_id: int, request: dict[str, Any]) -> dict[str, Any]:
    """Add one correction (``op`` relabel | split | merge | trim | reset), apply, return the bouts.
    A bout is named by ``bout_index`` (as shown now) or by a time ``t_s`` inside it."""
    if request.get("op") is None:
        raise InputError("say which correction: op is one of relabel, split, merge, trim or reset.")
    with _LOCK:
        current = load(store, recording_id)
        if current is None:
            raise InputError("this recording has no bouts to correct (it has no knee angle of a motion, or it was "
                             "processed before bouts existed: reprocess it).")
        corrections = load_corrections(store, recording_id)
        op = request.get("op")
        if op == "reset":
            corrections = edit.empty()
        elif op == "trim":
            corrections["trim"] = edit.check_trim(request.get("t_start_s"), request.get("t_end_s"),
                                                  current["t_first_s"], current["t_last_s"])
        else:
            body = dict(request)
            if body.get("t_s") is None and body.get("bout_index") is not None:
                body["t_s"] = _time_of(current["bouts"], int(body["bout_index"]))
            checked = edit.check_edit(body)
            final, _ = edit.apply_corrections([Span(**s) for s in _json(store.results_dir(recording_id) / AUTO)],
                                              corrections)
            edit.apply_edit(final, checked)  # refuse now what would not apply
            corrections["edits"] = list(corrections.get("edits") or []) + [checked]
        _write_json(corrections_path(store, recording_id), corrections)
        return public(recording_id, refresh(store, recording_id))


def _time_of(current: list[dict[str, Any]], index: int) -> float:
    if not 0 <= index < len(current):
        raise InputError(f"there is no bout {index + 1}: this recording has {len(current)} bouts.")
    b = current[index]
    return 0.5 * (b["t_start_s"] + b["t_end_s"])

