"""``/api/users``: the admin manages their club's users."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response

from kneetrack.service import audit
from kneetrack.service.api.deps import AdminUser, DbDep
from kneetrack.service.api.params import Id
from kneetrack.service.api.routes.auth import address
from kneetrack.service.auth import accounts
from kneetrack.service.auth.schemas import UserCreate, UserPublic, UserUpdate
from kneetrack.service.auth.tokens import utc
from kneetrack.service.errors import BadRequest
from kneetrack.service.models import Club, User
from kneetrack.vocab import AuditAction

router = APIRouter(prefix="/users", tags=["users"])


def _public(u: User) -> UserPublic:
    return UserPublic(id=u.id, username=u.username, role=u.role, athlete_id=u.athlete_id, created_at=utc(u.created_at))


@router.get("", response_model=list[UserPublic])
def list_users(admin: AdminUser, db: DbDep):
    return [_public(u) for u in accounts.club_users(db, admin)]


@router.post("", status_code=201, response_model=UserPublic)
def create_user(body: UserCreate, admin: AdminUser, request: Request, db: DbDep):
    user = accounts.create_user(db, db.get(Club, admin.club_id), body.username, body.password, body.role,
                                body.athlete_id)
    audit.record(db, admin, AuditAction.USER, target=f"user {user.username}", address=address(request),
                 detail={"created": str(user.role)})
    return _public(user)


@router.patch("/{user_id}", response_model=UserPublic)
def update_user(user_id: Id, body: UserUpdate, admin: AdminUser, request: Request, db: DbDep):
    user = accounts.club_user(db, admin, user_id)
    if user.id == admin.id and body.role is not None and body.role != user.role:
        raise BadRequest("You cannot change your own role; ask another admin.")
    accounts.update_user(db, user, role=body.role, password=body.password, athlete_id=body.athlete_id,
                         athlete_given="athlete_id" in body.model_fields_set)
    audit.record(db, admin, AuditAction.USER, target=f"user {user.username}", address=address(request),
                 detail={"changed": sorted(body.model_fields_set - {"password"}) + (
                     ["password"] if body.password is not None else [])})
    return _public(user)


@router.delete("/{user_id}", status_code=204)
def delete_user(user_id: Id, admin: AdminUser, request: Request, db: DbDep):
    user = accounts.club_user(db, admin, user_id)
    if user.id == admin.id:
        raise BadRequest("You cannot remove your own account.")
    audit.record(db, admin, AuditAction.USER, target=f"user {user.username}", address=address(request),
                 detail={"removed": True})
    db.delete(user)
    return Response(status_code=204)
