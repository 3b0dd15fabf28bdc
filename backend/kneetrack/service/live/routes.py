"""HTTP and WebSocket routes of the live feature (thin: parse, call the hub, answer).

The service app includes ``rest_router`` (behind its log-in dependency) and ``socket_router``
(each socket checks credentials with :func:`kneetrack.service.auth.access.admit_socket`), and creates ``app.state.live_hub = LiveHub(settings, hooks=...)``
in its lifespan; :func:`kneetrack.service.live.app.create_live_app` does the same standalone.
"""

from __future__ import annotations

import asyncio
import logging
from typing import Literal

from fastapi import APIRouter, HTTPException, Request, WebSocket
from pydantic import BaseModel
from starlette.websockets import WebSocketDisconnect, WebSocketState

from kneetrack.service.api.params import Id
from kneetrack.service.audit import AuditDep
from kneetrack.service.auth.access import admit_socket, request_sees_session, socket_recheck
from kneetrack.service.live import protocol as P
from kneetrack.service.live.cluster import OwnerUnreachable
from kneetrack.service.live.flood import CLOSE_POLICY, InvalidFrames
from kneetrack.service.live.hub import LiveHub, Viewer
from kneetrack.service.live.ingest import handle_ingest
from kneetrack.service.live.phases import PhaseConflict
from kneetrack.vocab import AuditAction, PhaseRequest

log = logging.getLogger(__name__)
rest_router = APIRouter(tags=["live"])
socket_router = APIRouter(tags=["live"])
CLOSE_UNKNOWN_SESSION = 4404
CLOSE_TRY_AGAIN = 1013  # the session's server process does not answer yet (several server processes)


class PhaseRequestBody(BaseModel):
    phase: Literal[PhaseRequest.values()]  # type: ignore[valid-type]


def _hub(conn: Request | WebSocket) -> LiveHub:
    hub = getattr(conn.app.state, "live_hub", None)
    if hub is None:
        raise HTTPException(503, detail="live streaming is not set up on this server (no live hub).")
    return hub


async def _check_visible(hub: LiveHub, session_id: int, request: Request) -> None:
    if not await request_sees_session(request, session_id) or not await hub.session_exists(session_id):
        raise HTTPException(404, detail=f"session {session_id} does not exist.")


@rest_router.get("/api/sessions/{session_id}/live")
async def get_live_state(session_id: Id, request: Request) -> dict:
    """Current live state: phase, gateway connected, samples received, calibration, recording id."""
    hub = _hub(request)
    await _check_visible(hub, session_id, request)
    return await hub.live_snapshot(session_id)


@rest_router.post("/api/sessions/{session_id}/live/phase")
async def set_live_phase(session_id: Id, body: PhaseRequestBody, request: Request, audit: AuditDep) -> dict:
    """Drive the live session: still (10 s), aa (20 s), accept/redo the calibration, live, stop.
    An accepted request is an audit event (``change``, detail ``live_phase``); a refused one changed nothing."""
    hub = _hub(request)
    await _check_visible(hub, session_id, request)
    try:
        out = await hub.request_phase(session_id, body.phase)
    except PhaseConflict as exc:
        raise HTTPException(409, detail=str(exc)) from None
    await audit.in_thread(AuditAction.CHANGE, session_id=session_id, target=f"session {session_id}",
                          detail={"live_phase": body.phase})
    return out


async def _reject_unknown(ws: WebSocket, hub: LiveHub, session_id: int, visible: bool) -> bool:
    if visible and await hub.session_exists(session_id):
        return False
    await ws.send_text(P.error_message("unknown_session", f"session {session_id} does not exist.", fatal=True))
    await ws.close(code=CLOSE_UNKNOWN_SESSION)
    return True


@socket_router.websocket("/ws/sessions/{session_id}/ingest")
async def ingest_socket(ws: WebSocket, session_id: Id) -> None:
    """Sensor gateway stream: hello, then samples (JSON or binary); acks, gaps, resume."""
    hub = _hub(ws)
    access = await admit_socket(ws, session_id, ingest=True)
    if not access.allowed:
        return
    await ws.accept()
    if await _reject_unknown(ws, hub, session_id, access.visible):
        return
    try:
        async with hub.gateway_session(session_id) as sess:
            await handle_ingest(ws, sess, hello_timeout_s=hub.hello_timeout_s,
                                recheck=socket_recheck(ws, access))
    except OwnerUnreachable as exc:
        await ws.send_text(P.error_message("owner_unreachable", exc.message))
        await ws.close(code=CLOSE_TRY_AGAIN)


async def _relay(ws: WebSocket, viewer: Viewer) -> None:
    while True:
        for msg in await viewer.next_messages():
            await ws.send_text(msg)


async def _viewer_receiver(ws: WebSocket) -> None:
    """Viewers only listen (or send ``ping``, which needs no answer); anything else is an error, and
    too many of those too fast close the socket (1008, live/flood.py)."""
    invalid = InvalidFrames()
    while True:
        msg = await ws.receive()
        if msg["type"] == "websocket.disconnect":
            return
        if msg.get("bytes") is not None:
            error = P.error_message("bad_message", "viewers send no binary frames; they only listen (or send ping).")
        else:
            try:
                obj = P.parse_json_object(msg.get("text") or "")
            except P.ProtocolError as exc:
                error = P.error_message("bad_message", str(exc))
            else:
                if obj["type"] == "ping":
                    continue
                error = P.error_message("unknown_type", f"unknown message type {P.show(obj['type'])}; "
                                        "viewers only listen (or send ping).")
        await ws.send_text(error)
        reason = invalid.add()
        if reason is not None:
            await ws.send_text(InvalidFrames.fatal_message(reason))
            await ws.close(code=CLOSE_POLICY, reason=reason)
            return


@socket_router.websocket("/ws/sessions/{session_id}/live")
async def live_socket(ws: WebSocket, session_id: Id) -> None:
    """Browser view: phase, calibration, angle (25-50 Hz), stride and error messages."""
    hub = _hub(ws)
    access = await admit_socket(ws, session_id, ingest=False)
    if not access.allowed:
        return
    await ws.accept()
    if await _reject_unknown(ws, hub, session_id, access.visible):
        return
    try:
        viewer = await hub.open_viewer(session_id)  # the viewer's messages come through the hub, not the session
    except OwnerUnreachable as exc:
        await ws.send_text(P.error_message("owner_unreachable", exc.message))
        await ws.close(code=CLOSE_TRY_AGAIN)
        return
    tasks = [asyncio.create_task(_relay(ws, viewer)), asyncio.create_task(_viewer_receiver(ws))]
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        await hub.close_viewer(session_id, viewer)
        if ws.client_state == WebSocketState.CONNECTED:
            try:
                await ws.close()
            except (RuntimeError, WebSocketDisconnect):
                pass


router = APIRouter()  # both, for the standalone live app (live/app.py)
router.include_router(rest_router)
router.include_router(socket_router)
