"""The job store named by a URL: SQLite (embedded) or PostgreSQL (scale-out).

Apart from service.store so that the interface module never imports its backends,
which import it: the imports run store <- store_sql <- store_sqlite/store_postgres <- here.
"""

from __future__ import annotations

from .store import JobStore


def open_store(url: str, *, schema: str | None = None) -> JobStore:
    """The backend named by the URL scheme (sqlite:/// or postgresql://)."""
    if url.startswith("sqlite:///"):
        from .store_sqlite import SqliteStore

        return SqliteStore(url.removeprefix("sqlite:///"))
    if url.startswith(("postgresql://", "postgres://")):
        from .store_postgres import PostgresStore

        return PostgresStore(url, schema=schema)
    raise ValueError(f"unsupported store URL {url.split(':', 1)[0]!r}: use sqlite:///PATH or postgresql://")
