"""Issue 32 item 3: what one tenant's hostile webhook receiver costs the deliverer. Loopback
only, bounded in time; the receivers are raw sockets on 127.0.0.1.

    python benchmarks/bench_webhooks.py [--only memory|trickle] [--body-mib 1024]
                                        [--trickle-interval 5] [--trickle-bytes 31]

memory:  a receiver answers 200 with `Content-Length: 1 GiB` and sends the GiB of zeros as
         fast as it is taken; a deliverer process (its own process, a `deliver_due` pass:
         the code of the `runout serve` / worker thread) POSTs to it. Its resident memory
         before, at its peak (VmHWM) and after, and the bytes the receiver got rid of.
trickle: tenant `slow`'s receiver answers a status line, then a header byte every
         --trickle-interval s (--trickle-bytes of them); tenant `other`'s answers at once.
         Both webhooks fall due together (slow's first). With one deliverer (the embedded
         set-up): how long `other` waited for its POST and how long the slow attempt held
         on. With two deliverers (two workers): how many times the slow one was POSTed
         while its first POST was still in flight (a lapsed claim posts it twice).
         Each run ends when the first slow connection ends (cut or finished).

Default settings (RUNOUT_WEBHOOK_TIMEOUT_S 10, poll 1 s), RUNOUT_WEBHOOK_ALLOWED_HOSTS
["127.0.0.1"]. To measure another checkout's code, put it first on the path:
`PYTHONPATH=/path/to/checkout python benchmarks/bench_webhooks.py` (the line `code` says
which service/webhooks.py ran).
"""
from __future__ import annotations

import argparse
import json
import select
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from _service import tiny_request  # noqa: E402 (benchmarks/ is the script's folder)

REQUEST = tiny_request(outputs=("runout",))


def settings(data_dir: Path):
    from service.settings import Settings

    return Settings(data_dir=data_dir, webhook_allowed_hosts=["127.0.0.1"])


def ended_job(store, tenant: str, url: str):
    from service import webhooks

    if store.webhook_secret(tenant) is None:
        webhooks.rotate_secret(store, tenant)
    job, _ = store.create_job(tenant, REQUEST, notify_url=url)
    return job


def read_request(conn: socket.socket) -> None:
    data = b""
    while b"\r\n\r\n" not in data:
        chunk = conn.recv(65536)
        if not chunk:
            return
        data += chunk
    head, _, body = data.partition(b"\r\n\r\n")
    length = next((int(line.split(b":", 1)[1]) for line in head.split(b"\r\n")
                   if line.lower().startswith(b"content-length:")), 0)
    while len(body) < length:
        chunk = conn.recv(65536)
        if not chunk:
            return
        body += chunk


class Server:
    """A TCP server on 127.0.0.1, a thread per connection running `answer(conn, record)`;
    `records`: one dict per connection (start, end, bytes sent, how it ended)."""

    def __init__(self, answer):
        self.answer, self.records, self.stop = answer, [], threading.Event()
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.url = f"http://127.0.0.1:{self.sock.getsockname()[1]}/hook"
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self):
        while not self.stop.is_set():
            try:
                conn, _ = self.sock.accept()
            except OSError:
                continue
            record = {"start": time.monotonic(), "end": None, "sent": 0, "ended": None}
            self.records.append(record)
            threading.Thread(target=self._one, args=(conn, record), daemon=True).start()

    def _one(self, conn, record):
        with conn:
            conn.settimeout(60)
            try:
                read_request(conn)
                record["request_at"] = time.monotonic()
                record["ended"] = self.answer(conn, record, self.stop) or "answered"
            except OSError as exc:
                record["ended"] = f"cut ({type(exc).__name__})"
            record["end"] = time.monotonic()

    def close(self):
        self.stop.set()
        self.sock.close()


# -- memory -----------------------------------------------------------------------------
def status_kb(field: str) -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1])
    return -1


def child_memory(data_dir: str) -> None:
    """In the deliverer's own process: one deliver_due pass; memory before, peak, after."""
    import gc

    from service import webhooks
    from service.store_sqlite import SqliteStore

    store = SqliteStore(Path(data_dir) / "jobs.sqlite3")
    s = settings(Path(data_dir))
    gc.collect()
    before = status_kb("VmRSS")
    t0 = time.monotonic()
    done = webhooks.deliver_due(store, s)
    wall = time.monotonic() - t0
    gc.collect()
    notify = store.get_job(next(iter(done))).notify if done else {}
    print(json.dumps({"rss_before_mb": before / 1024, "rss_peak_mb": status_kb("VmHWM") / 1024,
                      "rss_after_mb": status_kb("VmRSS") / 1024, "wall_s": round(wall, 2), "outcome": done,
                      "last_status_code": notify.get("last_status_code"), "last_error": notify.get("last_error")}))
    store.close()


def bench_memory(body_bytes: int) -> dict:
    from service.store_sqlite import SqliteStore

    def huge(conn, record, stop):
        conn.sendall(b"HTTP/1.1 200 OK\r\nContent-Length: %d\r\nContent-Type: text/plain\r\n\r\n" % body_bytes)
        chunk = b"\0" * 2**20
        while record["sent"] < body_bytes and not stop.is_set():
            conn.sendall(chunk[:body_bytes - record["sent"]])
            record["sent"] += min(len(chunk), body_bytes - record["sent"])

    server = Server(huge)
    with tempfile.TemporaryDirectory() as tmp:
        store = SqliteStore(Path(tmp) / "jobs.sqlite3")
        job = ended_job(store, "team-a", server.url)
        store.request_cancel(job.id)  # ended: due
        store.close()
        child = subprocess.run([sys.executable, __file__, "--child-memory", tmp], capture_output=True, text=True,
                               timeout=300)
    server.close()
    if child.returncode != 0:
        raise SystemExit(child.stderr)
    result = json.loads(child.stdout.strip().splitlines()[-1])
    record = server.records[0] if server.records else {}
    result.update(announced_bytes=body_bytes, receiver_sent_bytes=record.get("sent"),
                  receiver_ended=record.get("ended"))
    return result


# -- trickle ----------------------------------------------------------------------------
def bench_trickle(deliverers: int, interval_s: float, count: int) -> dict:
    from service import webhooks
    from service.store_sqlite import SqliteStore

    def trickle(conn, record, stop):
        conn.sendall(b"HTTP/1.1 200 OK\r\nX-Slow: ")
        for _ in range(count):
            readable, _, _ = select.select([conn], [], [], interval_s)
            if stop.is_set():
                return "stopped"
            if readable and conn.recv(1, socket.MSG_PEEK) == b"":
                return "cut by the client"
            conn.sendall(b"a")
            record["sent"] += 1
        conn.sendall(b"\r\nContent-Length: 0\r\n\r\n")
        return "finished"

    def fast(conn, record, stop):
        conn.sendall(b"HTTP/1.1 200 OK\r\nContent-Length: 0\r\n\r\n")

    slow, other = Server(trickle), Server(fast)
    stop = threading.Event()
    with tempfile.TemporaryDirectory() as tmp:
        s = settings(Path(tmp))
        store = SqliteStore(Path(tmp) / "jobs.sqlite3")
        first = ended_job(store, "slow", slow.url)
        second = ended_job(store, "other", other.url)
        threads = [webhooks.start_delivery_thread(s, stop) for _ in range(deliverers)]
        due_at = time.monotonic()
        store.request_cancel(first.id)  # both due now, the slow one first
        store.request_cancel(second.id)
        limit = due_at + count * interval_s + 60
        while time.monotonic() < limit and not (slow.records and slow.records[0]["end"] is not None):
            time.sleep(0.05)
        first_end = slow.records[0]["end"] if slow.records else None
        posts_while_in_flight = sum(1 for r in slow.records if first_end is None or r["start"] <= first_end)
        while time.monotonic() < limit and not other.records:
            time.sleep(0.05)
        other_at = other.records[0].get("request_at") if other.records else None
        stop.set()
        for thread in threads:
            thread.join(15)
        slow_notify = store.get_job(first.id).notify
        store.close()
    slow.close()
    other.close()
    return {"deliverers": deliverers, "trickle": f"{count} bytes, one every {interval_s:g} s",
            "other_tenant_delay_s": None if other_at is None else round(other_at - due_at, 2),
            "slow_first_attempt_held_s": None if first_end is None else round(first_end - slow.records[0]["start"], 2),
            "slow_first_attempt": slow.records[0]["ended"] if slow.records else None,
            "slow_header_bytes_taken": slow.records[0]["sent"] if slow.records else None,
            "slow_posts_while_the_first_was_in_flight": posts_while_in_flight,
            "slow_last_error": slow_notify.get("last_error")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=["memory", "trickle"])
    parser.add_argument("--body-mib", type=int, default=1024)
    parser.add_argument("--trickle-interval", type=float, default=5.0)
    parser.add_argument("--trickle-bytes", type=int, default=31)
    parser.add_argument("--child-memory", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child_memory:
        child_memory(args.child_memory)
        return
    import service.webhooks

    print("code", service.webhooks.__file__, flush=True)
    if args.only in (None, "memory"):
        print("WEBHOOK_MEMORY", json.dumps(bench_memory(args.body_mib * 2**20)), flush=True)
    if args.only in (None, "trickle"):
        for deliverers in (1, 2):
            result = bench_trickle(deliverers, args.trickle_interval, args.trickle_bytes)
            print("WEBHOOK_TRICKLE", json.dumps(result), flush=True)


if __name__ == "__main__":
    main()
