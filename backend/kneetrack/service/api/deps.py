"""``Annotated`` dependency aliases for the routes (shared resources live on
``app.state``, created in the lifespan)."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Annotated

from fastapi import Depends, Request
from sqlalchemy.orm import Session as DbSession
from sqlalchemy.orm import sessionmaker

from kneetrack.service.auth.access import current_user, require_role
from kneetrack.service.auth.ratelimit import LoginLimiter
from kneetrack.service.db import session_scope
from kneetrack.service.jobs import JobRunner
from kneetrack.service.models import User
from kneetrack.service.settings import Settings
from kneetrack.service.storage import FileStore
from kneetrack.vocab import UserRole


def _settings(request: Request) -> Settings:
    return request.app.state.settings


def _factory(request: Request) -> sessionmaker[DbSession]:
    return request.app.state.sessionmaker


def _db(request: Request) -> Iterator[DbSession]:
    with session_scope(request.app.state.sessionmaker) as db:
        yield db


def _store(request: Request) -> FileStore:
    return request.app.state.store


def _jobs(request: Request) -> JobRunner:
    return request.app.state.jobs


SettingsDep = Annotated[Settings, Depends(_settings)]
SessionFactoryDep = Annotated[sessionmaker[DbSession], Depends(_factory)]
# scope="function": commit before the response is sent, so a client that reads right after
# a 201 finds the row (the default "request" scope would commit after the response).
DbDep = Annotated[DbSession, Depends(_db, scope="function")]
StoreDep = Annotated[FileStore, Depends(_store)]
JobsDep = Annotated[JobRunner, Depends(_jobs)]


def _limiter(request: Request) -> LoginLimiter:
    return request.app.state.login_limiter


def _coach(user: Annotated[User, Depends(current_user)]) -> User:
    return require_role(user, UserRole.COACH, UserRole.ADMIN)


def _admin(user: Annotated[User, Depends(current_user)]) -> User:
    return require_role(user, UserRole.ADMIN)


LimiterDep = Annotated[LoginLimiter, Depends(_limiter)]
# The logged-in user (an ORM User, detached: read its columns, not its relationships).
CurrentUser = Annotated[User, Depends(current_user)]
CoachUser = Annotated[User, Depends(_coach)]  # a coach or an admin
AdminUser = Annotated[User, Depends(_admin)]
