"""The FastAPI application: `create_app(settings)` wires the services and routes.

Errors answer JSON `{"detail": ...}` whatever raised them: the library's own (404, 409,
422), a storage that cannot be written (507), and, as a last resort, anything else (500,
logged with its traceback). None of them closes the client's connection.
"""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import FastAPI, Request
from fastapi.responses import HTMLResponse, JSONResponse
from fastapi.staticfiles import StaticFiles
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.accounts import AccountStore
from app.api.routes import (
    access,
    agent,
    auth,
    datasets,
    demos,
    health,
    jobs,
    live,
    policies,
    robots,
    runs,
    teleop,
    viewer,
)
from app.api.validation import document_error_responses, install_input_validation
from app.core.config import Settings, get_settings
from app.core.storage import StorageError
from app.library.demo_files import DemoFileError
from app.library.demos import ConflictError, NotFoundError
from app.robots.hub import RobotHub
from app.security.guard import RequestGuard
from app.studio import Studio

API_VERSION = "0.1.0"
log = logging.getLogger("dolly.api")


class AnswerUnexpectedErrors:
    """The last resort for an exception no handler took: a JSON 500 whose `detail` names it,
    logged with its traceback, and the exception goes no further.

    Starlette's outermost ServerErrorMiddleware would answer 500 too, but then re-raises
    (for the server to log), and uvicorn closes the connection of any request whose app
    raised: the client's next request on that keep-alive connection fails. Added with
    `add_middleware`, this sits inside ServerErrorMiddleware, which then sees no exception.
    WebSockets and lifespan events pass through untouched (their code reports its own errors).
    """

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        response_started = False

        async def send_noting_the_start(message: Message) -> None:
            nonlocal response_started
            response_started = response_started or message["type"] == "http.response.start"
            await send(message)

        try:
            await self.app(scope, receive, send_noting_the_start)
        except Exception as error:
            log.exception("%s %s failed", scope["method"], scope["path"])
            if response_started:
                raise  # part of a response is out: only closing the connection tells the client
            cause = str(error).strip().splitlines()  # the first line: SQLAlchemy's go on with the SQL
            detail = f"internal error: {type(error).__name__}" + (f": {cause[0]}" if cause else "")
            await JSONResponse(status_code=500, content={"detail": detail})(scope, receive, send)


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or get_settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        # Built here, on the event loop it serves, from the studio the app holds now (tests
        # may swap it in after create_app); it fails runs a stopped server left behind.
        app.state.robots = RobotHub(app.state.studio)
        yield
        await app.state.robots.close()
        if app.state.viewer is not None:
            app.state.viewer.close()
            app.state.viewer = None
        app.state.studio.close()

    app = FastAPI(
        title="Dolly Studio",
        version=API_VERSION,
        description="Record, curate and version dolly-in demonstrations; train and deploy policies.",
        lifespan=lifespan,
    )
    app.state.studio = Studio(settings)
    app.state.teleop = teleop.TeleopHub(settings.teleop_mapping)
    # The 3D view (app.viewer.server.StudioViewer), which `dolly up` starts: the server's, like
    # the hubs, not the Studio's, which the worker builds too and which holds stored data only.
    app.state.viewer = None

    @app.exception_handler(NotFoundError)
    async def _not_found(_: Request, error: NotFoundError) -> JSONResponse:
        return JSONResponse(status_code=404, content={"detail": str(error)})

    @app.exception_handler(ConflictError)
    async def _conflict(_: Request, error: ConflictError) -> JSONResponse:
        return JSONResponse(status_code=409, content={"detail": str(error)})

    @app.exception_handler(DemoFileError)
    async def _bad_file(_: Request, error: DemoFileError) -> JSONResponse:
        return JSONResponse(status_code=422, content={"detail": str(error)})

    @app.exception_handler(StorageError)
    async def _storage_failed(request: Request, error: StorageError) -> JSONResponse:
        # The server's fault, not the request's: 507 Insufficient Storage (WebDAV's, the one
        # status that says "could not store"), the detail naming the key, place and reason.
        log.error("%s %s: %s", request.method, request.url.path, error, exc_info=error)
        return JSONResponse(status_code=507, content={"detail": str(error)})

    # Middleware added later runs earlier: unexpected errors outermost, then the guard
    # (Host, Origin, who is asking), then the body limits and checks of bad input.
    install_input_validation(app, settings)
    app.add_middleware(RequestGuard, settings=settings, accounts=_accounts_of)
    app.add_middleware(AnswerUnexpectedErrors)

    app.include_router(health.router, prefix="/api")
    app.include_router(auth.router, prefix="/api")
    app.include_router(access.router, prefix="/api")
    app.include_router(demos.router, prefix="/api")
    app.include_router(datasets.router, prefix="/api")
    app.include_router(jobs.router, prefix="/api")
    app.include_router(policies.router, prefix="/api")
    app.include_router(viewer.router, prefix="/api")
    app.include_router(robots.router, prefix="/api")
    app.include_router(runs.router, prefix="/api")
    app.include_router(teleop.router)
    app.include_router(agent.router)
    app.include_router(live.router)
    _serve_frontend(app, settings.frontend_dir)
    document_error_responses(app)
    return app


def _accounts_of(scope: Scope) -> AccountStore:
    # Looked up per request, not captured: tests swap the studio in after create_app.
    accounts: AccountStore = scope["app"].state.studio.accounts
    return accounts


FRONTEND_MISSING = """<!doctype html><title>Dolly Studio</title>
<h1>Dolly Studio</h1><p>The browser UI is not built. Run <code>make run</code> (or
<code>npm ci && npm run build</code> in <code>frontend/</code>). The API is at
<a href="/docs">/docs</a>.</p>"""


def _serve_frontend(app: FastAPI, folder: Path) -> None:
    """The built UI at `/`, after every API route (which therefore take precedence)."""
    if (folder / "index.html").is_file():
        app.mount("/", StaticFiles(directory=folder, html=True), name="frontend")
        return

    @app.get("/", include_in_schema=False)
    def frontend_missing() -> HTMLResponse:
        return HTMLResponse(FRONTEND_MISSING)
