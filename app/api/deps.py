"""Dependencies shared by the route modules."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Annotated

from fastapi import Depends, HTTPException, Request, status
from starlette.requests import HTTPConnection

from app.accounts import Principal, Role
from app.robots.hub import RobotHub
from app.studio import Studio

if TYPE_CHECKING:
    from app.viewer.server import StudioViewer


def get_studio(request: Request) -> Studio:
    studio: Studio = request.app.state.studio
    return studio


StudioDep = Annotated[Studio, Depends(get_studio)]


def get_hub(request: Request) -> RobotHub:
    hub: RobotHub = request.app.state.robots
    return hub


HubDep = Annotated[RobotHub, Depends(get_hub)]


def get_viewer(connection: HTTPConnection) -> StudioViewer | None:
    viewer: StudioViewer | None = connection.app.state.viewer
    return viewer


ViewerDep = Annotated["StudioViewer | None", Depends(get_viewer)]
"""The 3D view, when the server runs one (`dolly up`; None under `dolly serve`). A string
here: viser loads only when a viewer is started, and FastAPI needs no type to call this."""


def bearer_token(authorization: str | None) -> str | None:
    """The token of an `Authorization: Bearer <token>` header (the scheme in any case)."""
    if not authorization:
        return None
    scheme, _, token = authorization.strip().partition(" ")
    token = token.strip()
    return token if scheme.lower() == "bearer" and token else None


def current_principal(connection: HTTPConnection) -> Principal:
    """Who the request acts as, as the request guard (app.security.guard) found it."""
    principal = connection.scope.get("state", {}).get("principal")
    if not isinstance(principal, Principal):
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED, "sign in or send an API token", headers={"WWW-Authenticate": "Bearer"}
        )
    return principal


PrincipalDep = Annotated[Principal, Depends(current_principal)]


def require_role(needed: Role) -> Callable[[Principal], Principal]:
    """A dependency refusing (403) a principal whose role is below `needed`."""

    def check(principal: PrincipalDep) -> Principal:
        if not principal.allows(needed):
            raise HTTPException(
                status.HTTP_403_FORBIDDEN,
                f"this needs the {needed.value} role; {principal.name} is {principal.role.value}",
            )
        return principal

    return check


AdminOnly = Depends(require_role(Role.admin))
"""`dependencies=[AdminOnly]` on a route: only admins (the guard already requires operator
for every POST, PUT, PATCH and DELETE, and viewer for every other request)."""
