"""Demo tags: rows created and linked race-free, inside the caller's transaction.

Requests adding the same new tag at once all succeed, and the tag exists once (see
`ensure_tags`); every way of tagging passes `link_tags`, which holds a demo to
TAGS_PER_DEMO_MAX tags. Nothing here commits: the caller's session does, or rolls back.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from sqlalchemy import delete, func
from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.orm.attributes import set_committed_value
from sqlalchemy.sql import Executable
from sqlmodel import Session, SQLModel, col, select

from app.library.errors import ConflictError
from app.models import TAGS_PER_DEMO_MAX, Demo, DemoTagLink, Tag


def _insert_new(session: Session, model: type[SQLModel], rows: list[dict[str, object]], unique: list[str]) -> None:
    """INSERT the rows, skipping those whose `unique` columns another row already holds.

    `ON CONFLICT DO NOTHING` leaves the check to the database, which sees every
    transaction: a row another one inserts at the same moment makes PostgreSQL wait for
    it and then skip ours, and SQLite runs one writer at a time. A lookup first and an
    insert after cannot see a row inserted in between (and failed with a UNIQUE error).
    """
    if not rows:
        return
    statement: Executable
    if session.get_bind().dialect.name == "postgresql":
        statement = postgresql.insert(model).values(rows).on_conflict_do_nothing(index_elements=unique)
    else:
        statement = sqlite.insert(model).values(rows).on_conflict_do_nothing(index_elements=unique)
    session.execute(statement)


def ensure_tags(session: Session, names: Iterable[str]) -> list[int]:
    """The ids of the tags `names` (in that order, once each), creating the new ones.

    Safe when requests add the same new tag at once. On PostgreSQL, a transaction that
    is creating a tag holds that name until it commits, so every transaction that
    changes tags takes its demos' row locks first (`DemoStore._get(lock=True)`,
    `DemoLibrary._existing`) and then creates its tags in one statement in name order: all
    take locks in one order, and none waits for another that waits for it.
    """
    wanted = list(dict.fromkeys(names))
    if not wanted:
        return []
    _insert_new(session, Tag, [{"name": name} for name in sorted(wanted)], ["name"])
    found = session.exec(select(Tag.name, Tag.id).where(col(Tag.name).in_(wanted))).all()
    ids = {name: tag_id for name, tag_id in found if tag_id is not None}
    return [ids[name] for name in wanted]


def link_tags(session: Session, demo_ids: Sequence[int], tag_ids: Sequence[int]) -> None:
    """Give every demo of `demo_ids` the tags of `tag_ids` (those it has already are kept).

    ConflictError (nothing is committed) when a demo would carry more than
    TAGS_PER_DEMO_MAX tags: the one place every way of tagging passes."""
    rows: list[dict[str, object]] = [
        {"demo_id": demo_id, "tag_id": tag_id} for demo_id in sorted(demo_ids) for tag_id in sorted(tag_ids)
    ]
    _insert_new(session, DemoTagLink, rows, ["demo_id", "tag_id"])
    if not rows:
        return
    count = func.count(col(DemoTagLink.tag_id))
    crowded = session.exec(
        select(col(DemoTagLink.demo_id), count)
        .where(col(DemoTagLink.demo_id).in_(demo_ids))
        .group_by(col(DemoTagLink.demo_id))
        .having(count > TAGS_PER_DEMO_MAX)
        .limit(1)
    ).first()
    if crowded is not None:
        session.rollback()
        demo_id, tags = crowded
        raise ConflictError(f"demo {demo_id} would have {tags} tags; a demo has at most {TAGS_PER_DEMO_MAX}")


def set_tags(session: Session, demo: Demo, names: Iterable[str]) -> None:
    """Make `names` the demo's tags: links are removed and added by statements that do
    not depend on what this session read before (two requests setting the same list at
    once both succeed); `demo.tags` is loaded afresh on next use."""
    assert demo.id is not None
    tag_ids = ensure_tags(session, names)
    session.execute(
        delete(DemoTagLink)
        .where(col(DemoTagLink.demo_id) == demo.id, col(DemoTagLink.tag_id).not_in(tag_ids))
        .execution_options(synchronize_session=False)
    )
    link_tags(session, [demo.id], tag_ids)
    session.expire(demo, ["tags"])


def unlink_tags(session: Session, demo_ids: Sequence[int], names: Sequence[str]) -> None:
    """Take the tags `names` off every demo of `demo_ids` (the tags themselves stay)."""
    removed = select(Tag.id).where(col(Tag.name).in_(names))
    session.execute(
        delete(DemoTagLink)
        .where(col(DemoTagLink.demo_id).in_(demo_ids), col(DemoTagLink.tag_id).in_(removed))
        .execution_options(synchronize_session=False)
    )


def load_tags(session: Session, demos: list[Demo]) -> None:
    """Fetch the tags of a page of demos in one query instead of one per demo."""
    ids = [d.id for d in demos]
    if not ids:
        return
    rows = session.exec(
        select(DemoTagLink.demo_id, Tag)
        .join(Tag, col(Tag.id) == col(DemoTagLink.tag_id))
        .where(col(DemoTagLink.demo_id).in_(ids))
    ).all()
    by_demo: dict[int, list[Tag]] = {}
    for demo_id, tag in rows:
        by_demo.setdefault(demo_id, []).append(tag)
    for demo in demos:
        assert demo.id is not None
        set_committed_value(demo, "tags", by_demo.get(demo.id, []))
