"""``/api/auth``: log in and out, who am I, password change; the open part (status, first-run
set-up, one-time log-in link) is ``open_router``, everything else needs a log-in."""

from __future__ import annotations

from fastapi import APIRouter, Query, Request, Response
from fastapi.responses import RedirectResponse

from kneetrack.service import audit
from kneetrack.service.api.deps import CurrentUser, DbDep, LimiterDep, SettingsDep
from kneetrack.service.auth import accounts, tokens
from kneetrack.service.auth.access import COOKIE, Unauthorized
from kneetrack.service.auth.schemas import LoginBody, MePublic, PasswordBody, SetupBody, StatusPublic, TokenPublic
from kneetrack.service.models import Club, Token, User
from kneetrack.service.settings import Settings
from kneetrack.vocab import AuditAction, TokenKind

open_router = APIRouter(prefix="/auth", tags=["auth"])
router = APIRouter(prefix="/auth", tags=["auth"])
_BAD_LOGIN = "Wrong user name or password."


def address(request: Request) -> str:
    return request.client.host if request.client else ""


def _log_in(db, settings: Settings, request: Request, response: Response, user: User) -> TokenPublic:
    secret, _ = tokens.issue(db, settings, TokenKind.SESSION, user=user, address=address(request))
    response.set_cookie(COOKIE, secret, max_age=int(settings.session_hours * 3600), path="/", httponly=True,
                        samesite="strict", secure=request.url.scheme == "https")
    return TokenPublic(access_token=secret)


@open_router.post("/login", response_model=TokenPublic, responses={401: {}, 429: {}})
def login(body: LoginBody, request: Request, response: Response, db: DbDep, settings: SettingsDep,
          limiter: LimiterDep):
    limiter.hit(body.username, address(request))
    user = accounts.authenticate(db, body.username, body.password)
    if user is None:
        audit.record(db, None, AuditAction.LOGIN_FAILED, target=f"user {body.username.strip()[:100]}",
                     address=address(request))
        db.commit()  # kept although the answer is an error
        raise Unauthorized(_BAD_LOGIN)
    audit.record(db, user, AuditAction.LOGIN, target=f"user {user.username}", address=address(request))
    return _log_in(db, settings, request, response, user)


@open_router.get("/status", response_model=StatusPublic)
def status(db: DbDep):
    return StatusPublic(setup_required=accounts.n_users(db) == 0)


@open_router.post("/setup", response_model=TokenPublic, responses={404: {}})
def setup(body: SetupBody, request: Request, response: Response, db: DbDep, settings: SettingsDep):
    """Create the first admin with the set-up link's token (printed by ``kneetrack serve``)."""
    user = accounts.first_admin(db, body.token, body.username, body.password, body.club)
    audit.record(db, user, AuditAction.USER, target=f"user {user.username}", address=address(request),
                 detail={"created": "first admin"})
    return _log_in(db, settings, request, response, user)


@open_router.get("/link", status_code=303, response_class=RedirectResponse, responses={401: {}})
def login_link(request: Request, db: DbDep, settings: SettingsDep, token: str = Query(max_length=200)):
    """A one-time log-in link (``kneetrack demo`` prints one): sets the cookie, goes to the dashboard."""
    row = tokens.consume(db, token, TokenKind.LOGIN_LINK)
    user = db.get(User, row.user_id) if row is not None and row.user_id is not None else None
    if user is None:
        raise Unauthorized("This log-in link was used already or has expired; log in with your name and password.")
    audit.record(db, user, AuditAction.LOGIN, target=f"user {user.username}", address=address(request),
                 detail={"via": "link"})
    redirect = RedirectResponse("/", status_code=303)
    _log_in(db, settings, request, redirect, user)
    return redirect


@router.post("/logout", status_code=204)
def logout(user: CurrentUser, request: Request, db: DbDep):
    row = db.get(Token, request.state.token_id)
    if row is not None:
        tokens.revoke(db, row)
    audit.record(db, user, AuditAction.LOGOUT, target=f"user {user.username}", address=address(request))
    out = Response(status_code=204)
    out.delete_cookie(COOKIE, path="/", httponly=True, samesite="strict")
    return out


@router.get("/me", response_model=MePublic)
def me(user: CurrentUser, db: DbDep):
    club = db.get(Club, user.club_id)
    return MePublic(id=user.id, username=user.username, role=user.role, club={"id": club.id, "name": club.name},
                    athlete_id=user.athlete_id)


@router.post("/password", status_code=204, responses={401: {}})
def change_password(body: PasswordBody, user: CurrentUser, request: Request, db: DbDep, limiter: LimiterDep):
    """A new password; the user's other sessions end (this one goes on)."""
    limiter.hit(user.username, address(request))
    row = db.get(User, user.id)
    if accounts.authenticate(db, row.username, body.current_password) is None:
        raise Unauthorized("The current password is wrong.")
    accounts.set_password(db, row, body.new_password, keep=db.get(Token, request.state.token_id))
    audit.record(db, row, AuditAction.USER, target=f"user {row.username}", address=address(request),
                 detail={"changed": "password"})
    return Response(status_code=204)
