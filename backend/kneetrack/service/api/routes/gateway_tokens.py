"""Gateway tokens: a sensor gateway's token for one live session's ingest socket (and nothing else)."""

from __future__ import annotations

import io

import segno
from fastapi import APIRouter, Request, Response
from sqlalchemy import select

from kneetrack.service import audit, crud
from kneetrack.service.api.deps import CoachUser, DbDep, SettingsDep
from kneetrack.service.api.params import Id
from kneetrack.service.api.routes.auth import address
from kneetrack.service.auth import tokens
from kneetrack.service.auth.schemas import GatewayTokenCreate, GatewayTokenCreated, GatewayTokenPublic
from kneetrack.service.auth.tokens import utc
from kneetrack.service.errors import NotFound
from kneetrack.service.models import Token
from kneetrack.vocab import AuditAction, TokenKind

router = APIRouter(tags=["live"])


def ingest_url(request: Request, session_id: int) -> str:
    scheme = "wss" if request.url.scheme == "https" else "ws"
    return f"{scheme}://{request.url.netloc}/ws/sessions/{session_id}/ingest"


def qr_svg(text: str) -> str:
    buf = io.BytesIO()
    segno.make(text, error="m").save(buf, kind="svg", scale=4, xmldecl=False, svgns=True)
    return buf.getvalue().decode("utf-8")


@router.post("/sessions/{session_id}/gateway-tokens", status_code=201, response_model=GatewayTokenCreated)
def create_gateway_token(session_id: Id, user: CoachUser, request: Request, db: DbDep, settings: SettingsDep,
                         body: GatewayTokenCreate | None = None):
    """A token for the session's ingest socket, shown once (as text and as a QR code of the link)."""
    s = crud.get_session(db, user, session_id)
    body = body or GatewayTokenCreate()
    secret, row = tokens.issue(db, settings, TokenKind.GATEWAY, user=None, session_id=s.id, label=body.label,
                               address=address(request))
    audit.record(db, user, AuditAction.CHANGE, athlete_id=s.athlete_id, target=f"session {s.id}",
                 address=address(request), detail={"gateway_token": row.id})
    url = ingest_url(request, s.id)
    return GatewayTokenCreated(id=row.id, token=secret, label=row.label, created_at=utc(row.created_at), ingest_url=url,
                               qr_svg=qr_svg(f"{url}?token={secret}"))


@router.get("/sessions/{session_id}/gateway-tokens", response_model=list[GatewayTokenPublic])
def list_gateway_tokens(session_id: Id, user: CoachUser, db: DbDep):
    s = crud.get_session(db, user, session_id)
    rows = db.scalars(select(Token).where(Token.kind == TokenKind.GATEWAY, Token.session_id == s.id)
                      .order_by(Token.id))
    return [GatewayTokenPublic(id=r.id, label=r.label, created_at=utc(r.created_at), revoked=r.revoked_at is not None)
            for r in rows]


@router.delete("/gateway-tokens/{token_id}", status_code=204)
def revoke_gateway_token(token_id: Id, user: CoachUser, request: Request, db: DbDep):
    row = db.get(Token, token_id)
    if row is None or row.kind != TokenKind.GATEWAY or row.session_id is None:
        raise NotFound("Gateway token", token_id)
    try:
        s = crud.get_session(db, user, row.session_id)
    except NotFound:
        raise NotFound("Gateway token", token_id) from None
    tokens.revoke(db, row)
    audit.record(db, user, AuditAction.CHANGE, athlete_id=s.athlete_id, target=f"session {s.id}",
                 address=address(request), detail={"gateway_token_revoked": row.id})
    return Response(status_code=204)
