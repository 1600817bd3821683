"""/ws/teleop: drive the simulated robot from the browser and record takes.

One teleop session at a time (one robot, one operator): a second tab is told
"studio busy" and closed with code 4409, and can connect once the first has gone. The
session steps at 30 Hz on the server's clock, in one worker thread of its own so that
the event loop never waits for physics or rendering, and so that input, commands and
steps are applied in order.

The ticker never dies silently: a step that raises is logged and reported to the client
(an `error` with `about: "tick"`), and the ticker tries again after `TICK_ERROR_BACKOFF_S`.
"""

from __future__ import annotations

import asyncio
import logging
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import TYPE_CHECKING, Any

import anyio
from fastapi import APIRouter, WebSocket, WebSocketDisconnect
from pydantic import BaseModel

from app.accounts import Role
from app.security.live_credentials import close_when_credentials_end
from app.teleop import protocol as p
from app.teleop.mapping import StickMapping

if TYPE_CHECKING:
    from app.teleop.session import TeleopSession

router = APIRouter(tags=["teleop"])
log = logging.getLogger(__name__)

TICK_ERROR_BACKOFF_S = 1.0
"""After a step that raised, wait this long before the next (seconds): a step that keeps
failing is retried once a second, not in a tight loop at 30 Hz."""


class TeleopHub:
    """Who holds the robot: at most one session."""

    def __init__(self, mapping: StickMapping, on_tick: Any = None) -> None:
        self.mapping = mapping
        self.on_tick = on_tick
        """Called with the session after each step (the 3D viewer follows the robot)."""
        self._lock = threading.Lock()
        self.active = False

    def acquire(self) -> bool:
        with self._lock:
            if self.active:
                return False
            self.active = True
            return True

    def release(self) -> None:
        with self._lock:
            self.active = False


async def _send(websocket: WebSocket, message: BaseModel) -> None:
    await websocket.send_text(message.model_dump_json())


@router.websocket("/ws/teleop")
async def teleop(websocket: WebSocket) -> None:
    hub: TeleopHub = websocket.app.state.teleop
    studio = websocket.app.state.studio
    await websocket.accept()
    if not hub.acquire():
        await _send(websocket, p.Error(message="studio busy: another tab is driving the robot", about="connect"))
        await websocket.close(code=p.CLOSE_BUSY, reason="studio busy")
        return
    from app.teleop.rollout import registry_loader
    from app.teleop.session import TeleopSession  # the simulator: loaded on the first drive, not at start

    loop = asyncio.get_running_loop()
    worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="teleop")
    session: TeleopSession | None = None
    ticker: asyncio.Task[None] | None = None
    credentials = asyncio.create_task(close_when_credentials_end(websocket, Role.operator))
    try:
        session = await loop.run_in_executor(
            worker, lambda: TeleopSession(studio.library, hub.mapping, load_policy=registry_loader(studio.policies))
        )
        await _send(websocket, session.hello())
        ticker = asyncio.create_task(_tick_forever(websocket, session, worker, hub))
        await _receive_forever(websocket, session, worker)
    except WebSocketDisconnect:
        pass
    finally:
        # A closing connection may arrive as a cancellation (anyio's is level-triggered, so
        # every unshielded await would be cancelled again): shield the whole clean-up, the
        # ticker's end included, so that a take in progress is kept and the robot is freed.
        with anyio.CancelScope(shield=True):
            credentials.cancel()
            if ticker is not None:
                ticker.cancel()
            await asyncio.gather(credentials, *([ticker] if ticker is not None else []), return_exceptions=True)
            if session is not None:
                try:
                    await loop.run_in_executor(worker, session.close)
                except Exception:  # the robot must be freed all the same
                    log.exception("teleop: closing the session failed")
        worker.shutdown(wait=False)
        hub.release()


async def _receive_forever(websocket: WebSocket, session: TeleopSession, worker: ThreadPoolExecutor) -> None:
    from app.teleop.session import SessionError

    loop = asyncio.get_running_loop()
    while True:
        event = await websocket.receive()
        if event["type"] == "websocket.disconnect":
            raise WebSocketDisconnect(event.get("code", 1000))
        text = event.get("text")
        raw: str | bytes = text if text is not None else (event.get("bytes") or b"")
        if len(raw) > p.MAX_MESSAGE_BYTES:
            await websocket.close(code=p.CLOSE_TOO_BIG, reason=f"message over {p.MAX_MESSAGE_BYTES} bytes")
            raise WebSocketDisconnect(p.CLOSE_TOO_BIG)
        try:
            message = p.parse_client_message(raw)
        except p.ProtocolError as error:  # nothing of it is applied: a refused input drives nothing
            await _send(websocket, p.Error(message=str(error), about=error.about))
            continue
        try:
            replies = await loop.run_in_executor(worker, session.handle, message)
        except SessionError as error:
            await _send(websocket, p.Error(message=str(error), about=message.type))
            continue
        except Exception as error:  # a failed save must not end the session: the take is kept
            await _send(websocket, p.Error(message=f"{message.type} failed: {error}", about=message.type))
            continue
        for reply in replies:
            await _send(websocket, reply)


async def _tick_forever(
    websocket: WebSocket, session: TeleopSession, worker: ThreadPoolExecutor, hub: TeleopHub
) -> None:
    loop = asyncio.get_running_loop()
    period = 1.0 / session.env.config.control_hz
    next_tick = loop.time()
    failing: str | None = None  # the error of the steps failing in a row: logged and told once
    frame_failing: str | None = None  # the same for frames
    while True:
        telemetry: p.Telemetry | None = None
        try:
            telemetry = await loop.run_in_executor(worker, session.step)
            if hub.on_tick is not None:
                hub.on_tick(session)
        except Exception as error:
            reason = f"{type(error).__name__}: {error}"
            if reason != failing:
                log.exception("teleop: a control step failed; trying again every %.0f s", TICK_ERROR_BACKOFF_S)
                await _send(websocket, p.Error(message=f"a control step failed: {reason}", about="tick"))
            failing = reason
        else:
            if failing is not None:
                log.info("teleop: control steps work again")
            failing = None
        # The session's own notices (a failed flush): read after the step that made them,
        # in this loop only, so the worker thread never appends while this reads.
        for notice in session.pop_messages():
            await _send(websocket, notice)
        if telemetry is None:
            await asyncio.sleep(TICK_ERROR_BACKOFF_S)
            next_tick = loop.time()
            continue
        # The step's telemetry first (it says what the robot did: a takeover obeyed), then
        # its picture, rendered meanwhile: the frame never delays the news.
        await websocket.send_text(telemetry.model_dump_json())
        try:
            frame = await loop.run_in_executor(worker, session.frame)
        except Exception as error:
            reason = f"{type(error).__name__}: {error}"
            if reason != frame_failing:
                log.exception("teleop: rendering a frame failed")
                await _send(websocket, p.Error(message=f"a frame failed: {reason}", about="tick"))
            frame_failing = reason
        else:
            frame_failing = None
            await websocket.send_bytes(frame)
        next_tick += period
        delay = next_tick - loop.time()
        if delay < -period:  # fell behind (a slow client or machine): do not try to catch up
            next_tick = loop.time()
            delay = 0.0
        await asyncio.sleep(max(0.0, delay))
