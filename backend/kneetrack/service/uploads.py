"""Uploads: stream the body to disk (storage.receive_multipart), validate the
form, then create the database rows in a worker thread and queue the job."""

from __future__ import annotations

from typing import Any

from fastapi import Request
from starlette.concurrency import run_in_threadpool

from kneetrack.errors import KneetrackError
from kneetrack.service import crud, results
from kneetrack.service.db import session_scope
from kneetrack.service.errors import NeedsConfirmation, Unprocessable
from kneetrack.service.messages import coach_message
from kneetrack.service.models import StoredFile
from kneetrack.service.settings import Settings
from kneetrack.service.storage import receive_multipart
from kneetrack.vocab import FileRole, JobStatus

OTHER_LEG = "other_leg"  # the question of a reference that looks like the other knee's
CONFIRM_OTHER_LEG = "confirm_other_leg"  # the form field that answers it: use it anyway


def other_leg_question(rec, file_name: str, doubt: str) -> str:
    side = rec.session.side
    other = "left" if side == "right" else "right"
    kept = " Its previous reference is kept." if rec.reference_metrics else ""
    return (f"{file_name} looks like the {other} knee's angle: {doubt}. This recording is of the {side} knee, so "
            f"the reference was not used.{kept} If it is the {side} knee's, use it anyway.")


def _in_db(request: Request, fn, *args):
    def run():
        with session_scope(request.app.state.sessionmaker) as db:
            return fn(db, *args)

    return run_in_threadpool(run)


def _limits(settings: Settings) -> dict[str, int]:
    return {"limit_bytes": settings.max_upload_bytes, "max_fields": settings.max_form_fields,
            "max_field_bytes": settings.max_form_field_bytes}


async def upload_recording(request: Request, session_id: int) -> dict[str, Any]:
    state, user = request.app.state, request.state.user
    side = await _in_db(request, lambda db: crud.get_session(db, user, session_id).side)  # 404 before the body
    form = await receive_multipart(request.headers, request.stream(), state.store.new_staging_dir(),
                                   file_fields=FileRole.values(), **_limits(state.settings))
    try:
        options = crud.validate_upload_form(form, side)
        rec_id = await _in_db(request, lambda db: crud.create_recording(db, user, state.store, session_id,
                                                                         form, options).id)
    finally:
        form.discard()
    state.jobs.submit(rec_id)
    return {"id": rec_id, "status": JobStatus.QUEUED}


async def upload_reference(request: Request, recording_id: int) -> dict[str, Any]:
    state, user = request.app.state, request.state.user
    await _in_db(request, crud.get_recording, user, recording_id)
    form = await receive_multipart(request.headers, request.stream(), state.store.new_staging_dir(),
                                   file_fields=(FileRole.FILE,), **_limits(state.settings))

    confirmed = form.fields.get(CONFIRM_OTHER_LEG, "").strip().lower() in ("1", "yes", "true")

    def store_and_score(db):
        rec = crud.get_recording(db, user, recording_id)
        stored = crud.add_reference(db, state.store, rec, form)
        db.commit()  # the file is kept whatever the parse says
        if rec.status != JobStatus.DONE:
            return {"status": "pending", "detail": "The reference is stored; its metrics are computed when "
                    "the recording has finished processing.", "recording_id": rec.id}
        try:
            metrics = results.compute_reference(state.store, rec)
        except KneetrackError as exc:
            stored.role = StoredFile.REFERENCE_REJECTED
            db.commit()
            names = {state.store.abspath(stored.rel_path): stored.name}
            raise Unprocessable(f"The reference file could not be used: {coach_message(str(exc), names)}") from None
        doubt = None if confirmed else results.other_leg_doubt(state.store, rec, stored.name)
        if doubt:  # kept as received, not used: the previous reference stays until the coach confirms
            stored.role = StoredFile.REFERENCE_REJECTED
            db.commit()
            raise NeedsConfirmation(other_leg_question(rec, stored.name, doubt), question=OTHER_LEG)
        rec.reference_metrics = metrics
        return metrics

    try:
        return await _in_db(request, store_and_score)
    finally:
        form.discard()
