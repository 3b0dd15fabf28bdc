"""Domain errors of the service, each carrying its HTTP meaning, and the one
handler that maps them (and kneetrack's own input errors) to JSON."""

from __future__ import annotations

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from kneetrack.errors import KneetrackError
from kneetrack.service.messages import coach_message


class ServiceError(Exception):
    """Base: ``status_code`` and a message a coach understands."""

    status_code = 400

    def __init__(self, message: str):
        self.message = message
        super().__init__(message)


class NotFound(ServiceError):
    status_code = 404

    def __init__(self, what: str, ident: object):
        super().__init__(f"{what} {ident} does not exist.")


class BadRequest(ServiceError):
    status_code = 400


class Unprocessable(ServiceError):
    status_code = 422


class UploadTooLarge(ServiceError):
    status_code = 413

    def __init__(self, limit_bytes: int):
        mb = limit_bytes / (1024 * 1024)
        super().__init__(
            f"The upload is larger than the server's limit of {mb:g} MB. Split the recording, or ask the "
            "administrator to raise KNEETRACK_MAX_UPLOAD_MB."
        )


class VideoTooLarge(ServiceError):
    status_code = 413

    def __init__(self, limit_bytes: int):
        mb = limit_bytes / (1024 * 1024)
        super().__init__(f"The video is larger than the server's limit for videos ({mb:.4g} MB). Trim it to the "
                         "part you need on the phone, or ask the administrator to raise the video limit.")


class UnsupportedMedia(ServiceError):
    status_code = 415


class FormTooLarge(ServiceError):
    """Too many text fields in an upload form, or too many bytes of them."""

    status_code = 413


class Conflict(ServiceError):
    status_code = 409


class NeedsConfirmation(Conflict):
    """A request that may be what the user wants, or a mistake: they are asked (``question`` names what
    to confirm; the answer carries it besides ``detail``) and nothing changed."""

    def __init__(self, message: str, question: str):
        self.question = question
        super().__init__(message)


def install_error_handlers(app: FastAPI) -> None:
    @app.exception_handler(ServiceError)
    async def _service_error(_: Request, exc: ServiceError) -> JSONResponse:
        body = {"detail": exc.message}
        if isinstance(exc, NeedsConfirmation):
            body["question"] = exc.question
        return JSONResponse(body, status_code=exc.status_code)

    @app.exception_handler(KneetrackError)
    async def _kneetrack_error(_: Request, exc: KneetrackError) -> JSONResponse:
        return JSONResponse({"detail": coach_message(str(exc))}, status_code=422)

    @app.exception_handler(RequestValidationError)
    async def _validation_error(_: Request, exc: RequestValidationError) -> JSONResponse:
        return JSONResponse(
            {"detail": validation_message(exc.errors()), "errors": _json_safe_errors(exc.errors())},
            status_code=422,
        )


def validation_message(errors: list[dict]) -> str:
    """One readable sentence from pydantic's error list, e.g.
    "side: Input should be 'left' or 'right'."."""
    parts = []
    for err in errors:
        kind = err.get("type", "")
        if kind == "json_invalid":
            ctx = err.get("ctx") or {}
            parts.append(f"The request body is not valid JSON ({ctx.get('error', 'decode error')} at "
                         f"character {err.get('loc', ('', '?'))[-1]})")
            continue
        loc = [str(p) for p in err.get("loc", ()) if p not in ("body", "query", "path", "form")]
        if not loc and kind == "missing":
            parts.append("The request needs a JSON body (Content-Type: application/json)")
            continue
        where = ".".join(loc) or "request"
        parts.append(f"{where}: {err.get('msg', 'invalid value')}")
    if not parts:
        return "The request is invalid."
    return "; ".join(parts) + "."


def _json_safe_errors(errors: list[dict]) -> list[dict]:
    return [{"loc": [str(p) for p in e.get("loc", ())], "msg": str(e.get("msg", ""))} for e in errors]
