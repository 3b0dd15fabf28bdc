"""Request and response bodies of the accounts routes (``/api/auth``, ``/api/users``, gateway tokens)."""

from __future__ import annotations

import datetime as dt

from pydantic import BaseModel, ConfigDict, Field

from kneetrack.vocab import UserRole


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class LoginBody(_Strict):
    username: str = Field(min_length=1, max_length=100)
    password: str = Field(min_length=1, max_length=1024)


class TokenPublic(BaseModel):
    access_token: str
    token_type: str = "bearer"


class SetupBody(_Strict):
    token: str = Field(min_length=1, max_length=200)
    username: str = Field(min_length=1, max_length=100)
    password: str = Field(min_length=1, max_length=1024)
    club: str = Field(min_length=1, max_length=200)


class PasswordBody(_Strict):
    current_password: str = Field(min_length=1, max_length=1024)
    new_password: str = Field(min_length=1, max_length=1024)


class StatusPublic(BaseModel):
    setup_required: bool


class ClubPublic(BaseModel):
    id: int
    name: str


class MePublic(BaseModel):
    id: int
    username: str
    role: UserRole
    club: ClubPublic
    athlete_id: int | None


class UserPublic(BaseModel):
    id: int
    username: str
    role: UserRole
    athlete_id: int | None
    created_at: dt.datetime


class UserCreate(_Strict):
    username: str = Field(min_length=1, max_length=100)
    password: str = Field(min_length=1, max_length=1024)
    role: UserRole
    athlete_id: int | None = Field(default=None, ge=1, le=2**63 - 1)


class UserUpdate(_Strict):
    role: UserRole | None = None
    password: str | None = Field(default=None, min_length=1, max_length=1024)
    athlete_id: int | None = Field(default=None, ge=1, le=2**63 - 1)


class GatewayTokenCreate(_Strict):
    label: str = Field(default="", max_length=200)


class GatewayTokenCreated(BaseModel):
    id: int
    token: str
    label: str
    created_at: dt.datetime
    ingest_url: str
    qr_svg: str


class GatewayTokenPublic(BaseModel):
    id: int
    label: str
    created_at: dt.datetime
    revoked: bool
