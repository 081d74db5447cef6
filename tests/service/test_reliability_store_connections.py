"""A PostgreSQL connection the server cuts (pg_terminate_backend, a restart, a proxy's idle
timeout) is not an error for the caller (issue 32, item 11): the store runs the statement
once more on a new connection. Before, every thread holding such a connection failed its
next statement once: a 500 from the API, a Celery task acknowledged with its job queued.

Each test has a database of its own, so that cutting "every connection of the service" is
`pg_terminate_backend` on every backend of that database but the test's own."""

from __future__ import annotations

import concurrent.futures
import contextlib
import uuid

import pytest
from service_support import PG_URL, ServiceProcesses, postgres_answers, tiny_request

pytestmark = pytest.mark.skipif(not postgres_answers(), reason=f"PostgreSQL does not answer at {PG_URL}")


def database_url(name: str) -> str:
    base, _, _ = PG_URL.rpartition("/")
    return f"{base}/{name}"


@contextlib.contextmanager
def private_database():
    """A fresh database (its URL), dropped afterwards with whatever is still connected to it."""
    import psycopg

    name = f"runout_rel_{uuid.uuid4().hex[:10]}"
    with psycopg.connect(PG_URL, autocommit=True) as admin:
        admin.execute(f"CREATE DATABASE {name}")
    try:
        yield database_url(name)
    finally:
        with psycopg.connect(PG_URL, autocommit=True) as admin:
            admin.execute(f"DROP DATABASE IF EXISTS {name} WITH (FORCE)")


def cut_connections(url: str) -> int:
    """pg_terminate_backend on every connection to the database of `url` (from outside it); how many."""
    import psycopg

    name = url.rpartition("/")[2]
    with psycopg.connect(PG_URL, autocommit=True) as admin:
        rows = admin.execute("SELECT pg_terminate_backend(pid) FROM pg_stat_activity WHERE datname = %s "
                             "AND pid <> pg_backend_pid()", (name,)).fetchall()
        # wait until they are gone, so that the next statement surely meets a cut connection
        for _ in range(100):
            left = admin.execute("SELECT count(*) FROM pg_stat_activity WHERE datname = %s", (name,)).fetchone()[0]
            if not left:
                break
            admin.execute("SELECT pg_sleep(0.05)")
    return len(rows)


def test_every_kind_of_statement_survives_a_cut_connection():
    """Reads, guarded writes and transactions, each right after its connection was cut."""
    from service.store_postgres import PostgresStore

    with private_database() as url:
        store = PostgresStore(url)
        try:
            job, _ = store.create_job("t", {"scene": 1}, idempotency_key="k")
            steps = [
                ("read", lambda: store.get_job(job.id).state == "queued"),
                ("list", lambda: [j.id for j in store.list_jobs("t")] == [job.id]),
                ("claim", lambda: store.claim(job.id, "w", 30, 3).attempt == 1),
                ("heartbeat", lambda: store.heartbeat(job.id, "w", 1, 30, progress={"fraction": 0.5}).held),
                ("transaction", lambda: store.create_job("t", {"scene": 2}, max_active=5)[1]),
                ("finish", lambda: store.finish(job.id, "w", 1, "succeeded", result={"ok": True})),
                ("reconcile", lambda: store.reconcile(3).requeued == ()),
                ("ping", lambda: store.ping() is None),
            ]
            for name, step in steps:
                assert cut_connections(url) >= 1, name
                assert step(), name
            assert store.get_job(job.id).state == "succeeded"
            assert len(store._connections) == 1  # the cut ones are forgotten, not kept
        finally:
            store.close()


def test_a_real_error_is_not_repeated():
    """Only a cut connection is retried: an error the server answers with stays an error."""
    import psycopg

    from service.store_postgres import PostgresStore

    with private_database() as url:
        store = PostgresStore(url)
        try:
            with pytest.raises(psycopg.errors.QueryCanceled):
                store._query("SET statement_timeout = 10; SELECT pg_sleep(1)")
            store._query("SET statement_timeout = 0")
            assert store._query("SELECT 1 AS one") == [{"one": 1}]
        finally:
            store.close()


def test_the_api_answers_after_its_connections_are_cut(tmp_path):
    """`runout serve` on PostgreSQL: several server threads hold connections (concurrent
    requests), all of them are cut, then the same requests and a POST: no 5xx."""
    with private_database() as url:
        service = ServiceProcesses(tmp_path / ".runout", {"RUNOUT_STORE_URL": url},
                                   serve_args=["--no-worker"]).start()
        try:
            with service.client() as client:
                job = client.submit(tiny_request(seed=3))

            def requests(_):
                import httpx

                headers = {"Authorization": f"Bearer {service.key}"}
                codes = []
                with httpx.Client(base_url=service.url, headers=headers, timeout=30) as http:
                    for path in (f"/v1/simulations/{job['id']}", "/v1/simulations", "/readyz"):
                        try:
                            codes.append(http.get(path).status_code)
                        except httpx.HTTPError as exc:  # the server answered a 500 and dropped the connection
                            codes.append(type(exc).__name__)
                return codes

            with concurrent.futures.ThreadPoolExecutor(8) as pool:  # several server threads get a connection
                before = [code for codes in pool.map(requests, range(16)) for code in codes]
            assert set(before) == {200}
            assert cut_connections(url) >= 2
            with concurrent.futures.ThreadPoolExecutor(8) as pool:
                after = [code for codes in pool.map(requests, range(16)) for code in codes]
            assert set(after) == {200}, after
            cut_connections(url)
            with service.client() as client:
                again = client.submit(tiny_request(seed=4), idempotency_key="after-the-cut")
                assert again["state"] == "queued"
            assert "store connection lost" in service.log.read_text()
        finally:
            service.stop()
