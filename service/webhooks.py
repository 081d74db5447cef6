"""Webhooks (issue 11): `notify.url` is POSTed the job resource once the job has ended.

Durable by construction: a job submitted with `notify.url` is stored with its webhook
`pending` in the same row, and the delivery is due as soon as that row reaches a final
state (succeeded, failed, cancelled), whichever statement writes it (a worker's publication,
a cancel, the reconciler), in the same write. A deliverer (`delivery_loop`: a thread of the
embedded local runner's supervisor and of every Celery worker's main process) takes due
deliveries with a guarded UPDATE (so two deliverers do not post the same attempt), POSTs,
and records the outcome on the job (`notify` block of the resource). A failed attempt (no
answer, or a status other than 2xx; redirects are not followed) is retried after
RUNOUT_WEBHOOK_BACKOFF_S x 2^(n-1), at most RUNOUT_WEBHOOK_BACKOFF_MAX_S, until the next
try would come later than RUNOUT_WEBHOOK_MAX_DELIVERY_S after the job ended: then `failed`.
Delivery is at least once (a deliverer that dies between the POST and recording it posts
again once its claim lapses, CLAIM_HOLD_S after its last renewal).

One receiver cannot hold the deliverer (issue 32, item 3): the POSTs run in a pool
(RUNOUT_WEBHOOK_CONCURRENCY in flight, RUNOUT_WEBHOOK_TENANT_CONCURRENCY of one tenant's, and
the due list gives every tenant its share), every attempt has a total deadline
(RUNOUT_WEBHOOK_TIMEOUT_S for resolving, connecting, TLS, sending and the answer together: a
watchdog shuts the socket down when it passes, so a receiver trickling a byte at a time is
cut off), at most RUNOUT_WEBHOOK_MAX_RESPONSE_BYTES of the answer's body is read and the rest
discarded (only the status counts), and the claim is renewed while the POST is in flight.

The body is the job resource as `GET` answers it (its `notify` block as it stood before this
attempt), signed `X-Runout-Signature: sha256=<hex HMAC-SHA256 of the raw body>` under the
tenant's webhook secret (`runout keys webhook-secret TENANT`; stored as is, since it signs).

Destinations: http(s) only (api_schemas.metadata), and RUNOUT_WEBHOOK_ALLOWED_HOSTS decides
where the service may connect, at submission (422 naming notify.url) and again before every
attempt, after resolving the name anew (DNS may have changed):
- empty (the default): any host whose every address is global (public), and so is every
  IPv4 address one of them embeds (IPv4-mapped ::ffff:a.b.c.d, IPv4-compatible ::a.b.c.d,
  SIIT ::ffff:0:a.b.c.d, NAT64 64:ff9b::/96 and 64:ff9b:1::/48, 6to4 2002::/16, Teredo's
  client); loopback, private, link-local (the cloud metadata address 169.254.169.254),
  shared, reserved and multicast addresses are refused;
- otherwise only what the list names: a host name (exact, case-insensitive; the operator
  vouches for where it points) or an IP address or CIDR network that every address of the
  host must lie in (private ones included: this is how an internal receiver is allowed).
The attempt then connects to one of the addresses it checked, never resolving again (which
also closes DNS rebinding), with the URL's host in `Host` and, for https, in SNI and the
certificate check (http.client on a socket connected to that address; no proxy).
"""

from __future__ import annotations

import http.client
import ipaddress
import json
import logging
import secrets
import socket
import ssl
import threading
import time
from collections import Counter
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import urlsplit

from api_schemas.webhook_signature import SIGNATURE_HEADER, sign

from .resources import PARENT_KINDS, job_resource, study_resource
from .store import Job, JobStore

log = logging.getLogger(__name__)

CLAIM_HOLD_S = 30.0  # a claimed delivery is held this long, renewed every third of it while its POST is in flight
BATCH = 20  # due deliveries looked at per pass


def new_secret() -> str:
    return "whsec_" + secrets.token_urlsafe(32)


def rotate_secret(store: JobStore, tenant: str) -> str:
    """Create or replace the tenant's webhook secret; the new secret."""
    if not tenant or len(tenant) > 200:
        raise ValueError("a tenant is 1 to 200 characters")
    secret = new_secret()
    store.set_webhook_secret(tenant, secret)
    return secret


# -- where the service may connect ------------------------------------------------------
def _address(text: str):
    address = ipaddress.ip_address(text.split("%", 1)[0])  # drop an IPv6 zone
    mapped = getattr(address, "ipv4_mapped", None)
    return mapped or address


_COMPATIBLE = ipaddress.ip_network("::/96")  # IPv4-compatible ::a.b.c.d (deprecated, RFC 4291)
_TRANSLATED = ipaddress.ip_network("::ffff:0:0:0/96")  # SIIT ::ffff:0:a.b.c.d (RFC 2765)
_NAT64 = ipaddress.ip_network("64:ff9b::/96")  # the well-known NAT64 prefix (RFC 6052)
_NAT64_LOCAL = ipaddress.ip_network("64:ff9b:1::/48")  # local-use NAT64 prefixes (RFC 8215)
# RFC 6052 2.2: where the IPv4 address lies after a NAT64 prefix of each length (bytes; byte 8 is skipped)
_RFC6052_BYTES = {48: (6, 7, 9, 10), 56: (7, 9, 10, 11), 64: (9, 10, 11, 12), 96: (12, 13, 14, 15)}


def embedded_ipv4(address) -> list:
    """The IPv4 addresses an IPv6 address leads to (NAT64, 6to4, Teredo, ...): a packet to it
    may reach them, so they are checked too. [] for an IPv4 address or a plain IPv6 one."""
    if address.version != 6:
        return []
    packed = address.packed
    found = []
    if address.ipv4_mapped is not None:
        found.append(address.ipv4_mapped)
    if address in _COMPATIBLE or address in _TRANSLATED or address in _NAT64:
        found.append(ipaddress.IPv4Address(packed[12:]))
    if address in _NAT64_LOCAL:  # the operator's prefix may be any of these lengths: every reading
        found.extend(ipaddress.IPv4Address(bytes(packed[i] for i in at)) for at in _RFC6052_BYTES.values())
    if address.sixtofour is not None:
        found.append(address.sixtofour)
    if address.teredo is not None:
        found.append(address.teredo[1])  # the client (un-obfuscated); the server part is the relay's
    return list(dict.fromkeys(found))


def _internal(address) -> bool:
    if not address.is_global or address.is_multicast:
        return True
    if address.version == 6 and address in _NAT64_LOCAL:  # RFC 8215: not globally reachable
        return True
    return any(not v4.is_global or v4.is_multicast for v4 in embedded_ipv4(address))


def _named(address) -> str:
    inside = embedded_ipv4(address)
    return f"{address} (-> {', '.join(map(str, inside))})" if inside and inside != [address] else str(address)


def resolve(host: str, port: int) -> list:
    """Every address `host` resolves to, in the resolver's order of preference (a literal
    address: itself)."""
    try:
        return [_address(host)]
    except ValueError:
        pass
    infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    return list(dict.fromkeys(_address(info[4][0]) for info in infos))


def _allowed_entries(allowed: list[str]) -> tuple[set[str], list]:
    names, networks = set(), []
    for entry in allowed:
        entry = entry.strip()
        try:
            networks.append(ipaddress.ip_network(entry, strict=False))
        except ValueError:
            names.add(entry.lower().rstrip("."))
    return names, networks


def check_destination(url: str, allowed: list[str], resolver=resolve, *, addresses_for_names: bool = True
                      ) -> tuple[str | None, list]:
    """(why the service must not POST to `url` under RUNOUT_WEBHOOK_ALLOWED_HOSTS, []) or
    (None, the addresses checked): the attempt connects to one of these and resolves nothing
    again. A host the list names is not checked (the operator vouches for it); it is still
    resolved here, once, unless `addresses_for_names` is false (at submission)."""
    parts = urlsplit(url)
    host = (parts.hostname or "").lower().rstrip(".")
    if parts.scheme not in ("http", "https") or not host:
        return "only http and https URLs with a host are allowed", []
    try:
        port = parts.port or (443 if parts.scheme == "https" else 80)
    except ValueError as exc:
        return f"bad port ({exc})", []
    names, networks = _allowed_entries(allowed)
    vouched = host in names
    if vouched and not addresses_for_names:
        return None, []
    try:
        addresses = [_address(host.strip("[]"))]
    except ValueError:
        addresses = None
    try:
        if addresses is None:
            addresses = resolver(host, port)
    except (OSError, UnicodeError) as exc:
        return f"host {host!r} does not resolve ({exc})", []
    if not addresses:
        return f"host {host!r} does not resolve", []
    if vouched:
        return None, addresses
    if allowed:
        outside = [a for a in addresses if not any(a.version == n.version and a in n for n in networks)]
        if outside:
            return (f"host {host!r} ({', '.join(map(str, outside))}) is not in RUNOUT_WEBHOOK_ALLOWED_HOSTS"), []
        return None, addresses
    internal = [a for a in addresses if _internal(a)]
    if internal:
        return (f"host {host!r} resolves to a non-public address ({', '.join(map(_named, internal))}); "
                "the service calls only public addresses unless RUNOUT_WEBHOOK_ALLOWED_HOSTS allows it"), []
    return None, addresses


def destination_problem(url: str, allowed: list[str], resolver=resolve) -> str | None:
    """Why the service must not POST to `url` under RUNOUT_WEBHOOK_ALLOWED_HOSTS, or None."""
    return check_destination(url, allowed, resolver, addresses_for_names=False)[0]


# -- the payload and one attempt --------------------------------------------------------
def resource_of(store: JobStore, job: Job, artifacts_dir: Path) -> dict:
    """The job's resource, as GET on it answers (a parent's, i.e. a study's, a sweep's, a
    calibration's or a prediction's, or an ensemble's, with its children)."""
    children = store.children(job.id)
    if job.kind in PARENT_KINDS:
        return study_resource(job, children, artifacts_dir)
    return job_resource(job, artifacts_dir, runs=children)


def next_try(attempts: int, settings) -> float:
    """Seconds from attempt `attempts` (1, 2, ...) to the next one."""
    return min(settings.webhook_backoff_s * 2.0 ** (attempts - 1), settings.webhook_backoff_max_s)


def _user_agent() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return f"runout-webhook/{version('runout')}"
    except PackageNotFoundError:
        return "runout-webhook"


# -- one attempt: a POST with a total deadline, to the address that was checked ---------
def _shut(sock) -> None:
    try:
        socket.socket.shutdown(sock, socket.SHUT_RDWR)  # the socket's own (SSLSocket's would drop its TLS state)
    except OSError:
        pass


class _Deadline:
    """The whole attempt's time (RUNOUT_WEBHOOK_TIMEOUT_S). When it passes, the sockets the
    attempt watches are shut down, which ends a blocked connect, send or read at once: a
    receiver trickling a byte at a time (each read well within any per-read timeout) cannot
    hold the attempt longer."""

    def __init__(self, seconds: float):
        self.seconds = seconds
        self.end = time.monotonic() + seconds
        self.expired = False
        self._over = False
        self._sockets: list = []
        self._lock = threading.Lock()
        self._timer = threading.Timer(seconds, self.expire)
        self._timer.daemon = True
        self._timer.start()

    def left(self) -> float:
        left = self.end - time.monotonic()
        if self.expired or left <= 0:
            raise TimeoutError("the attempt's deadline passed")
        return left

    def watch(self, sock) -> None:
        with self._lock:
            self._sockets.append(sock)
            if self.expired:
                _shut(sock)

    def expire(self) -> None:
        with self._lock:
            if self._over:
                return
            self.expired = True
            for sock in self._sockets:
                _shut(sock)

    def finish(self) -> None:
        with self._lock:
            self._over = True  # the connection is closed after this: never shut a reused descriptor
        self._timer.cancel()


_tls = None


def tls_context() -> ssl.SSLContext:
    """The TLS context of https webhooks: the system's CAs, the URL's host checked."""
    global _tls
    if _tls is None:
        _tls = ssl.create_default_context()
    return _tls


class _PinnedConnection(http.client.HTTPConnection):
    """HTTP(S) to `address`, one of the addresses checked, never resolving `host` again; the
    URL's host goes in `Host` (http.client writes it from host and port) and, for https, in
    SNI and the certificate check."""

    def __init__(self, host: str, port: int | None, address, tls: bool, deadline: _Deadline):
        self.default_port = 443 if tls else 80  # read by __init__ and by the Host header
        super().__init__(host, port, timeout=deadline.seconds)
        self._address, self._tls, self._deadline = address, tls, deadline

    def connect(self) -> None:
        sock = socket.create_connection((str(self._address), self.port), timeout=self._deadline.left())
        self.sock = sock
        self._deadline.watch(sock)
        if self._tls:
            self.sock = sock = tls_context().wrap_socket(sock, server_hostname=self.host,
                                                         do_handshake_on_connect=False)
            self._deadline.watch(sock)
            sock.do_handshake()


def _discard(response, limit: int) -> None:
    """Read at most `limit` bytes of the answer's body and drop them: the status is the
    answer, and a receiver announcing (or sending) a huge body costs nothing."""
    left = limit
    try:
        while left > 0:
            chunk = response.read(min(left, 16384))
            if not chunk:
                return
            left -= len(chunk)
    except (OSError, http.client.HTTPException, ValueError):
        pass  # the status has come; the body does not matter


def _send(url: str, addresses: list, body: bytes, headers: dict, deadline: _Deadline, max_response_bytes: int) -> int:
    """POST to the first of `addresses` that accepts a connection; the answer's status."""
    parts = urlsplit(url)
    target = (parts.path or "/") + (f"?{parts.query}" if parts.query else "")
    failure: Exception = OSError("no address to connect to")
    for address in addresses:
        conn = _PinnedConnection(parts.hostname, parts.port, address, parts.scheme == "https", deadline)
        try:
            try:
                conn.connect()
            except OSError as exc:  # refused, unreachable, TLS: the next address, if any
                failure = exc
                continue
            conn.request("POST", target, body=body, headers=headers)
            response = conn.getresponse()
            if deadline.expired:  # http.client takes the end of the stream for the end of the head
                raise TimeoutError("the attempt's deadline passed before the answer's head was complete")
            _discard(response, max_response_bytes)
            return response.status
        finally:
            conn.close()
    raise failure


@dataclass
class _Post:
    """What one attempt sends (built from the store by the deliverer's thread)."""

    url: str
    body: bytes | None  # None: nothing to sign with, `missing` says why
    headers: dict
    missing: str | None = None


def _post(post: _Post, settings, deadline: _Deadline) -> tuple[int | None, str | None]:
    """One attempt, in a pool thread (no store access): the destination checked (resolving
    once), the POST to an address checked; (status, error)."""
    try:
        problem, addresses = check_destination(post.url, settings.webhook_allowed_hosts)
        if problem is not None:
            return None, f"refused: {problem}"
        if post.body is None:
            return None, post.missing
        status = _send(post.url, addresses, post.body, post.headers, deadline, settings.webhook_max_response_bytes)
    except (OSError, http.client.HTTPException, ValueError) as exc:
        if deadline.expired or isinstance(exc, TimeoutError):
            return None, f"no complete answer within {deadline.seconds:g} s (RUNOUT_WEBHOOK_TIMEOUT_S)"
        return None, f"{type(exc).__name__}: {exc}"[:500]
    finally:
        deadline.finish()
    return status, (None if 200 <= status < 300 else f"HTTP {status}")


# -- the deliverer: claims, a pool of POSTs, renewals, outcomes -------------------------
@dataclass
class _Flight:
    job: Job  # as claimed
    now: float | None  # the pass's virtual time (tests), None: the clock
    t: float  # the attempt's time
    held_until: float  # notify_next_at as this deliverer last wrote it
    deadline: _Deadline
    future: Future
    started: float = field(default_factory=time.monotonic)
    renewed: float = field(default_factory=time.monotonic)


class Deliverer:
    """Due deliveries POSTed by a pool of RUNOUT_WEBHOOK_CONCURRENCY threads, at most
    RUNOUT_WEBHOOK_TENANT_CONCURRENCY of one tenant's at once. Every store access is made by
    the thread that calls start_due / renew / collect (one connection); the pool threads
    only resolve and POST."""

    def __init__(self, store: JobStore, settings):
        self.store, self.settings = store, settings
        self.per_tenant = min(settings.webhook_tenant_concurrency, settings.webhook_concurrency)
        self.landed = threading.Event()  # set whenever a POST ends
        self._flights: dict[str, _Flight] = {}
        self._pool = ThreadPoolExecutor(settings.webhook_concurrency, thread_name_prefix="webhook-post")

    @property
    def in_flight(self) -> int:
        return len(self._flights)

    def start_due(self, now: float | None = None, skip=()) -> list[str]:
        """Claim due deliveries and start their POSTs, as far as the limits allow; their ids."""
        free = self.settings.webhook_concurrency - len(self._flights)
        if free <= 0:
            return []
        t = time.time() if now is None else now
        busy = Counter(flight.job.tenant for flight in self._flights.values())
        started = []
        for job in self.store.due_deliveries(now=t, limit=BATCH, per_tenant=self.per_tenant):
            if len(started) >= free:
                break
            if job.id in self._flights or job.id in skip or busy[job.tenant] >= self.per_tenant:
                continue
            claimed = self.store.claim_delivery(job.id, CLAIM_HOLD_S, now=t)
            if claimed is None:  # another deliverer took it
                continue
            try:
                post = self._prepare(claimed)
            except Exception:  # one broken delivery must not stop the others; it is retried once the claim ends
                log.exception("webhook of job %s could not be prepared", job.id)
                continue
            deadline = _Deadline(self.settings.webhook_timeout_s)
            future = self._pool.submit(_post, post, self.settings, deadline)
            self._flights[job.id] = _Flight(claimed, now, t, claimed.notify_next_at, deadline, future)
            future.add_done_callback(lambda _: self.landed.set())
            busy[job.tenant] += 1
            started.append(job.id)
        return started

    def _prepare(self, job: Job) -> _Post:
        notify = job.notify or {}
        url = notify.get("url", "")
        secret = self.store.webhook_secret(job.tenant)
        if secret is None:
            return _Post(url, None, {}, f"tenant {job.tenant!r} has no webhook secret "
                                        "(runout keys webhook-secret TENANT)")
        body = json.dumps(resource_of(self.store, job, self.settings.resolved_artifacts_dir),
                          separators=(",", ":")).encode()
        attempts = int(notify.get("attempts") or 0) + 1
        headers = {"Content-Type": "application/json", SIGNATURE_HEADER: sign(secret, body),
                   "X-Runout-Job": job.id, "X-Runout-Attempt": str(attempts), "User-Agent": _user_agent()}
        return _Post(url, body, headers)

    def renew(self) -> None:
        """Keep the claims of the POSTs in flight alive (called every third of CLAIM_HOLD_S at
        least; each claim renewed once a quarter of it has passed), so that no other
        deliverer takes one while it is being posted."""
        for job_id, flight in list(self._flights.items()):
            clock = time.monotonic()
            if flight.future.done() or clock - flight.renewed < CLAIM_HOLD_S / 4:
                continue
            until = flight.t + (clock - flight.started) + CLAIM_HOLD_S  # on the pass's clock
            try:
                held = self.store.renew_delivery(job_id, flight.held_until, until)
            except Exception:
                log.exception("webhook claim of job %s could not be renewed", job_id)
                continue
            if held:
                flight.held_until, flight.renewed = until, clock
            else:
                flight.renewed = float("inf")  # lapsed or settled meanwhile: nothing more to keep
                log.warning("webhook claim of job %s was lost while its POST was in flight", job_id)

    def collect(self) -> dict[str, str]:
        """Record the outcome of every POST that has ended; {job id: its new notify state}."""
        self.landed.clear()  # before looking: a POST ending from here on sets it again
        done = {}
        for job_id, flight in list(self._flights.items()):
            if not flight.future.done():
                continue
            del self._flights[job_id]
            try:
                status, error = flight.future.result()
                done[job_id] = self._record(flight, status, error)
            except Exception:  # retried once the claim ends
                log.exception("webhook of job %s could not be attempted", job_id)
        return done

    def _record(self, flight: _Flight, status: int | None, error: str | None) -> str:
        job, t = flight.job, flight.t
        notify = dict(job.notify or {})
        attempts = int(notify.get("attempts") or 0) + 1
        notify.update(attempts=attempts, last_attempt_at=t, last_status_code=status, last_error=error)
        if error is None:
            state, next_at = "delivered", None
            notify["delivered_at"] = t
        else:
            after = time.time() if flight.now is None else t  # the clock: from the attempt's end
            next_at = after + next_try(attempts, self.settings)
            ended = job.finished_at if job.finished_at is not None else t
            state = "failed" if next_at > ended + self.settings.webhook_max_delivery_s else "pending"
            if state == "failed":
                next_at = None
                log.warning("webhook of job %s given up after %d attempt(s): %s", job.id, attempts, error)
        self.store.record_delivery(job.id, notify, state, next_at)
        return state

    def wait(self, timeout_s: float) -> None:
        """Until a POST ends, or `timeout_s`."""
        self.landed.wait(timeout_s)

    def close(self) -> None:
        """Stop: POSTs in flight are cut (their claims lapse and another deliverer retries them)."""
        for flight in self._flights.values():
            flight.deadline.expire()
        self._pool.shutdown(wait=False, cancel_futures=True)


def attempt(store: JobStore, settings, job: Job, now: float | None = None) -> str:
    """POST a claimed delivery once and record the outcome; the new notify state."""
    deliverer = Deliverer(store, settings)
    try:
        t = time.time() if now is None else now
        deadline = _Deadline(settings.webhook_timeout_s)
        future = deliverer._pool.submit(_post, deliverer._prepare(job), settings, deadline)
        status, error = future.result()
        return deliverer._record(_Flight(job, now, t, job.notify_next_at, deadline, future), status, error)
    finally:
        deliverer.close()


def deliver_due(store: JobStore, settings, now: float | None = None) -> dict[str, str]:
    """One pass: every due delivery attempted once (concurrently, within the limits);
    {job id: its new notify state}, once all have ended."""
    deliverer = Deliverer(store, settings)
    done: dict[str, str] = {}
    tried: set[str] = set()
    try:
        while True:
            tried.update(deliverer.start_due(now, skip=tried))
            if not deliverer.in_flight:
                return done
            deliverer.wait(CLAIM_HOLD_S / 3)
            deliverer.renew()
            done.update(deliverer.collect())
    finally:
        deliverer.close()


def delivery_loop(settings, stop: threading.Event) -> None:
    """Deliver due webhooks until `stop` is set: every RUNOUT_WEBHOOK_POLL_INTERVAL_S (and
    whenever a POST ends) outcomes are recorded, claims renewed and due deliveries started."""
    from .store_open import open_store

    store = open_store(settings.resolved_store_url, schema=settings.store_schema)
    deliverer = Deliverer(store, settings)
    try:
        while not stop.is_set():
            try:
                deliverer.collect()
                deliverer.renew()
                deliverer.start_due()
            except Exception:
                log.exception("webhook delivery pass failed")
            deliverer.wait(min(settings.webhook_poll_interval_s, CLAIM_HOLD_S / 3))
    finally:
        deliverer.close()
        store.close()


def start_delivery_thread(settings, stop: threading.Event) -> threading.Thread:
    thread = threading.Thread(target=delivery_loop, args=(settings, stop), name="webhooks", daemon=True)
    thread.start()
    return thread
