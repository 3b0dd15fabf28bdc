"""Users and clubs: creating, finding, changing; log-in; the first admin's set-up.
Used by the routes and by ``kneetrack users``. No HTTP here."""

from __future__ import annotations

import re

from sqlalchemy import func, select
from sqlalchemy.orm import Session as DbSession

from kneetrack.service.auth import passwords, tokens
from kneetrack.service.errors import BadRequest, Conflict, NotFound
from kneetrack.service.models import Athlete, Club, User, utcnow
from kneetrack.service.settings import Settings
from kneetrack.vocab import TokenKind, UserRole

_NAME = re.compile(r"^[A-Za-z0-9_.@+-]{1,100}$")
FIRST_CLUB = "Club"  # the club migration 0003 puts athletes from before accounts in


def n_users(db: DbSession) -> int:
    return db.scalar(select(func.count(User.id))) or 0


def find_user(db: DbSession, username: str) -> User | None:
    return db.scalar(select(User).where(User.username == username.strip()))


def club_named(db: DbSession, name: str, *, create: bool = True) -> Club:
    name = name.strip()
    if not name:
        raise BadRequest("The club needs a name.")
    club = db.scalar(select(Club).where(Club.name == name))
    if club is None:
        if not create:
            raise NotFound("Club", name)
        club = Club(name=name[:200])
        db.add(club)
        db.flush()
    return club


def _check_athlete(db: DbSession, club_id: int, role: UserRole, athlete_id: int | None) -> int | None:
    if role != UserRole.ATHLETE:
        if athlete_id is not None:
            raise BadRequest("Only an athlete's account is linked to an athlete (athlete_id).")
        return None
    if athlete_id is None:
        raise BadRequest("An athlete's account needs the athlete it belongs to (athlete_id).")
    a = db.get(Athlete, athlete_id)
    if a is None or a.club_id != club_id:
        raise NotFound("Athlete", athlete_id)
    return athlete_id


def _check_password(password: str) -> None:
    why = passwords.check_new_password(password)
    if why:
        raise BadRequest(why)


def create_user(db: DbSession, club: Club, username: str, password: str, role: UserRole,
                athlete_id: int | None = None) -> User:
    username = username.strip()
    if not _NAME.match(username):
        raise BadRequest("A user name is 1-100 letters, digits or . _ @ + - (no spaces).")
    if find_user(db, username) is not None:
        raise Conflict(f"The user name '{username}' is taken.")
    _check_password(password)
    role = UserRole(role)
    user = User(club_id=club.id, username=username, password_hash=passwords.hash_password(password), role=role,
                athlete_id=_check_athlete(db, club.id, role, athlete_id))
    db.add(user)
    db.flush()
    return user


def set_password(db: DbSession, user: User, password: str, *, keep: tokens.Token | None = None) -> None:
    """A new password; every log-in session of the user but ``keep`` ends."""
    _check_password(password)
    user.password_hash = passwords.hash_password(password)
    user.password_changed_at = utcnow()
    tokens.revoke_sessions(db, user.id, keep=keep)
    db.flush()


def update_user(db: DbSession, user: User, *, role: UserRole | None, password: str | None,
                athlete_id: int | None, athlete_given: bool) -> User:
    new_role = UserRole(role) if role is not None else user.role
    new_athlete = athlete_id if athlete_given else (user.athlete_id if new_role == UserRole.ATHLETE else None)
    user.athlete_id = _check_athlete(db, user.club_id, new_role, new_athlete)
    if new_role != user.role:
        user.role = new_role
        tokens.revoke_sessions(db, user.id)  # a changed role logs in again
    if password is not None:
        set_password(db, user, password)
    db.flush()
    return user


def authenticate(db: DbSession, username: str, password: str) -> User | None:
    """The user whose name and password these are (rehashing an outdated hash), or None."""
    user = find_user(db, username)
    if not passwords.verify_password(user.password_hash if user else None, password):
        return None
    if passwords.needs_rehash(user.password_hash):
        user.password_hash = passwords.hash_password(password)
    return user


def setup_link_token(db: DbSession, settings: Settings) -> str | None:
    """A new one-time set-up token when the database has no user yet, else None."""
    if n_users(db):
        return None
    secret, _ = tokens.issue(db, settings, TokenKind.SETUP, label="first admin")
    return secret


def first_admin(db: DbSession, token: str, username: str, password: str, club_name: str) -> User:
    """Create the first admin with a valid set-up token. Their club takes over the migration's
    club ("Club", athletes from before accounts) when it has no users, renamed to ``club_name``."""
    if n_users(db) or tokens.find(db, token, TokenKind.SETUP, touch=False) is None:
        raise NotFound("Set-up link", "(it was used or has expired; run `kneetrack users add` instead)")
    club_name = club_name.strip()
    club = db.scalar(select(Club).where(Club.name == FIRST_CLUB))
    if club is not None and not club.users and club_name and club_name != FIRST_CLUB:
        if db.scalar(select(Club).where(Club.name == club_name)) is None:
            club.name = club_name[:200]
        else:
            club = None
    club = club if club is not None else club_named(db, club_name)
    user = create_user(db, club, username, password, UserRole.ADMIN)
    tokens.consume(db, token, TokenKind.SETUP)
    return user


def club_user(db: DbSession, admin: User, user_id: int) -> User:
    """A user of the admin's club; another club's id is NotFound like a missing one."""
    u = db.get(User, user_id)
    if u is None or u.club_id != admin.club_id:
        raise NotFound("User", user_id)
    return u


def club_users(db: DbSession, admin: User) -> list[User]:
    return list(db.scalars(select(User).where(User.club_id == admin.club_id).order_by(User.username)))
