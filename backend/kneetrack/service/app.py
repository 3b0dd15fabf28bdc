"""``create_app(settings)``: the FastAPI application factory.

Shared resources (engine, session factory, file store, job runner, live hub)
are created in the lifespan, never at import; migrations run on startup.
"""

from __future__ import annotations

import logging
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import APIRouter, Depends, FastAPI
from fastapi.responses import FileResponse, HTMLResponse
from fastapi.staticfiles import StaticFiles
from starlette.concurrency import run_in_threadpool

import kneetrack
from kneetrack.service import api_docs
from kneetrack.service.api.routes import (
    athletes,
    audit,
    auth,
    bilateral,
    bouts,
    export,
    gateway_tokens,
    health,
    methods,
    recordings,
    session_files,
    sessions,
    users,
    videos,
)
from kneetrack.service.auth.access import current_user
from kneetrack.service.auth.ratelimit import LoginLimiter, storage_uri
from kneetrack.service.db import make_engine, make_sessionmaker, run_migrations
from kneetrack.service.errors import NotFound, install_error_handlers
from kneetrack.service.jobs import make_job_runner
from kneetrack.service.live.cluster import Cluster
from kneetrack.service.live.hub import LiveHub
from kneetrack.service.live.routes import rest_router as live_rest_router
from kneetrack.service.live.routes import socket_router as live_socket_router
from kneetrack.service.live_hooks import ServiceLiveHooks
from kneetrack.service.security import OriginCheck, SecurityHeaders, TrustedHostMiddleware
from kneetrack.service.settings import Settings, get_settings
from kneetrack.service.storage import SHARED_STAGING_IDLE_S, FileStore

log = logging.getLogger("kneetrack.service")


def plotly_js_path() -> Path | None:
    try:
        import plotly
    except ImportError:
        return None
    path = Path(plotly.__file__).resolve().parent / "package_data" / "plotly.min.js"
    return path if path.exists() else None


def _make_lifespan(settings: Settings):
    @asynccontextmanager
    async def lifespan(app: FastAPI):
        settings.data_dir.mkdir(parents=True, exist_ok=True)
        engine = make_engine(settings)
        if settings.run_migrations:
            await run_in_threadpool(run_migrations, engine)
        factory = make_sessionmaker(engine)
        store = FileStore(settings.data_dir)
        # with a broker, other processes share the folder: their uploads in progress are left alone
        stale = await run_in_threadpool(store.clear_staging, SHARED_STAGING_IDLE_S if settings.broker_url else 0.0)
        if stale:
            log.info("removed %d upload(s) left unfinished in incoming/ by a previous server", stale)
        jobs = make_job_runner(settings, factory, store)  # threads here, or enqueue-only (broker_url)
        app.state.settings, app.state.engine, app.state.sessionmaker = settings, engine, factory
        app.state.store, app.state.jobs = store, jobs
        cluster = Cluster.from_settings(settings) if settings.broker_url else None  # several server processes
        app.state.live_hub = LiveHub(settings, hooks=ServiceLiveHooks(factory, store, jobs).as_hooks(), cluster=cluster)
        await app.state.live_hub.start()
        if settings.resume_jobs and not settings.broker_url:  # with a broker, `kneetrack worker` resumes
            await run_in_threadpool(jobs.resume_unfinished)
        try:
            yield
        finally:
            await app.state.live_hub.close()
            await run_in_threadpool(jobs.shutdown)
            engine.dispose()

    return lifespan


def _static_router() -> APIRouter:
    router = APIRouter(include_in_schema=False)

    @router.get("/vendor/plotly.min.js")
    def plotly_js():
        path = plotly_js_path()
        if path is None:
            raise NotFound("File", "/vendor/plotly.min.js (install the 'plotly' Python package)")
        return FileResponse(path, media_type="application/javascript",
                            headers={"Cache-Control": "public, max-age=86400"})

    return router


def _hosts(settings: Settings) -> list[str]:
    """The allowed Host names, an IPv6 address also in brackets (as a Host header writes it)."""
    hosts = list(settings.allowed_hosts)
    return hosts + [f"[{h}]" for h in hosts if ":" in h and not h.startswith("[")]


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or get_settings()
    app = FastAPI(
        title="kneetrack",
        version=kneetrack.__version__,
        description="Knee flexion angle from thigh + shank IMUs: athletes, sessions, uploads, results.",
        lifespan=_make_lifespan(settings),
        docs_url=None,
        redoc_url=None,
    )
    app.state.settings = settings
    # the last added runs first: headers on every answer, then the Host check, then the Origin check
    app.add_middleware(OriginCheck, allowed_origins=settings.allowed_origins)
    app.add_middleware(TrustedHostMiddleware, allowed_hosts=_hosts(settings), www_redirect=False)
    app.add_middleware(SecurityHeaders)
    install_error_handlers(app)
    app.state.login_limiter = LoginLimiter(settings.login_rate_limit, storage_uri(settings))
    # Access control is decided here, once: every route of `api` needs a log-in (auth.access.current_user);
    # the open routes are listed on their own router; the live sockets check credentials themselves
    # (auth.access.admit_socket) before they accept.
    app.include_router(health.router)
    opened = APIRouter(prefix="/api")
    opened.include_router(auth.open_router)
    app.include_router(opened)
    api = APIRouter(prefix="/api", dependencies=[Depends(current_user)])
    for module in (auth, users, athletes, export, sessions, session_files, recordings, videos, bouts, methods, gateway_tokens, audit,
                   bilateral):
        api.include_router(module.router)
    app.include_router(api)
    app.include_router(live_rest_router, dependencies=[Depends(current_user)])
    app.include_router(live_socket_router)
    app.include_router(_static_router())
    api_docs.install(app)
    frontend = Path(settings.frontend_dir)
    if frontend.is_dir():
        app.mount("/", StaticFiles(directory=frontend, html=True), name="frontend")
    else:
        @app.get("/", include_in_schema=False)
        def no_frontend():
            return HTMLResponse(f"<h1>kneetrack</h1><p>The dashboard files were not found at {frontend}. "
                                "The API is at <a href='/docs'>/docs</a>.</p>")
    return app
