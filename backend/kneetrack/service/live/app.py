"""A minimal app with only the live routes (tests, benchmarks, a gateway dry run).

The real service (:func:`kneetrack.service.app.create_app`) includes the same router and
creates the hub in its own lifespan, with hooks into its database.
"""

from __future__ import annotations

from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import FastAPI

from kneetrack.service.live.hooks import Hooks
from kneetrack.service.live.hub import LiveHub
from kneetrack.service.live.routes import router


def create_live_app(data_dir: str | Path, hooks: Hooks | None = None) -> FastAPI:
    @asynccontextmanager
    async def lifespan(app: FastAPI):
        app.state.live_hub = LiveHub(data_dir=Path(data_dir), hooks=hooks)
        await app.state.live_hub.resume_all()
        try:
            yield
        finally:
            await app.state.live_hub.close()

    app = FastAPI(title="kneetrack live", lifespan=lifespan)
    app.state.open_sockets = True  # no accounts here: loopback tests, benchmarks, a gateway dry run
    app.include_router(router)
    return app
