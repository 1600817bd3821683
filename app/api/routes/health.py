"""GET /api/health: is the studio up, and on which database."""

from __future__ import annotations

from fastapi import APIRouter
from pydantic import BaseModel

from app.api.deps import StudioDep

router = APIRouter(tags=["health"])


class Health(BaseModel):
    status: str
    database: str


@router.get("/health", response_model=Health)
def health(studio: StudioDep) -> Health:
    return Health(status="ok", database=studio.db.engine.dialect.name)
