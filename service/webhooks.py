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
again after RUNOUT_WEBHOOK_TIMEOUT_S + CLAIM_MARGIN_S).

The body is the job resource as `GET` answers it (its `notify` block as it stood before this
attempt), signed `X-Runout-Signature: sha256=<hex HMAC-SHA256 of the raw body>` under the
tenant's webhook secret (`runout keys webhook-secret TENANT`; stored as is, since it signs).

Destinations: http(s) only (api_schemas.metadata), and RUNOUT_WEBHOOK_ALLOWED_HOSTS decides
where the service may connect, at submission (422 naming notify.url) and again before every
attempt, after resolving the name anew (DNS may have changed):
- empty (the default): any host whose every address is global (public); loopback, private,
  link-local (the cloud metadata address 169.254.169.254), shared, reserved and multicast
  addresses are refused;
- otherwise only what the list names: a host name (exact, case-insensitive; the operator
  vouches for where it points) or an IP address or CIDR network that every address of the
  host must lie in (private ones included: this is how an internal receiver is allowed).
"""

from __future__ import annotations

import ipaddress
import json
import logging
import secrets
import socket
import threading
import time
from pathlib import Path
from urllib.parse import urlsplit

import httpx

from api_schemas.webhook_signature import SIGNATURE_HEADER, sign

from .resources import PARENT_KINDS, job_resource, study_resource
from .store import Job, JobStore

log = logging.getLogger(__name__)

CLAIM_MARGIN_S = 30.0  # a claimed delivery is held this long beyond the POST timeout
BATCH = 20  # deliveries taken per pass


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


def resolve(host: str, port: int) -> list:
    """Every address `host` resolves to (a literal address: itself)."""
    try:
        return [_address(host)]
    except ValueError:
        pass
    infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    return sorted({_address(info[4][0]) for info in infos}, key=str)


def _allowed_entries(allowed: list[str]) -> tuple[set[str], list]:
    names, networks = set(), []
    for entry in allowed:
        entry = entry.strip()
        try:
            networks.append(ipaddress.ip_network(entry, strict=False))
        except ValueError:
            names.add(entry.lower().rstrip("."))
    return names, networks


def destination_problem(url: str, allowed: list[str], resolver=resolve) -> str | None:
    """Why the service must not POST to `url` under RUNOUT_WEBHOOK_ALLOWED_HOSTS, or None."""
    parts = urlsplit(url)
    host = (parts.hostname or "").lower().rstrip(".")
    if parts.scheme not in ("http", "https") or not host:
        return "only http and https URLs with a host are allowed"
    names, networks = _allowed_entries(allowed)
    if host in names:
        return None
    try:
        addresses = [_address(host.strip("[]"))]
    except ValueError:
        addresses = None
    try:
        if addresses is None:
            addresses = resolver(host, parts.port or (443 if parts.scheme == "https" else 80))
    except (OSError, UnicodeError) as exc:
        return f"host {host!r} does not resolve ({exc})"
    if not addresses:
        return f"host {host!r} does not resolve"
    if allowed:
        outside = [a for a in addresses if not any(a.version == n.version and a in n for n in networks)]
        if outside:
            return (f"host {host!r} ({', '.join(map(str, outside))}) is not in RUNOUT_WEBHOOK_ALLOWED_HOSTS")
        return None
    internal = [a for a in addresses if not a.is_global or a.is_multicast]
    if internal:
        return (f"host {host!r} resolves to a non-public address ({', '.join(map(str, internal))}); "
                "the service calls only public addresses unless RUNOUT_WEBHOOK_ALLOWED_HOSTS allows it")
    return None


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


def attempt(store: JobStore, settings, job: Job, now: float | None = None) -> str:
    """POST a claimed delivery once and record the outcome; the new notify state."""
    notify = dict(job.notify or {})
    t = time.time() if now is None else now
    attempts = int(notify.get("attempts") or 0) + 1
    status, error = None, None
    problem = destination_problem(notify.get("url", ""), settings.webhook_allowed_hosts)
    secret = store.webhook_secret(job.tenant)
    if problem is not None:
        error = f"refused: {problem}"
    elif secret is None:
        error = f"tenant {job.tenant!r} has no webhook secret (runout keys webhook-secret TENANT)"
    else:
        body = json.dumps(resource_of(store, job, settings.resolved_artifacts_dir), separators=(",", ":")).encode()
        headers = {"Content-Type": "application/json", SIGNATURE_HEADER: sign(secret, body),
                   "X-Runout-Job": job.id, "X-Runout-Attempt": str(attempts), "User-Agent": _user_agent()}
        try:
            response = httpx.post(notify["url"], content=body, headers=headers, timeout=settings.webhook_timeout_s,
                                  follow_redirects=False)
            status = response.status_code
            if not 200 <= status < 300:
                error = f"HTTP {status}"
        except httpx.HTTPError as exc:
            error = f"{type(exc).__name__}: {exc}"[:500]
    notify.update(attempts=attempts, last_attempt_at=t, last_status_code=status, last_error=error)
    if error is None:
        state, next_at = "delivered", None
        notify["delivered_at"] = t
    else:
        next_at = t + next_try(attempts, settings)
        ended = job.finished_at if job.finished_at is not None else t
        state = "failed" if next_at > ended + settings.webhook_max_delivery_s else "pending"
        if state == "failed":
            next_at = None
            log.warning("webhook of job %s given up after %d attempt(s): %s", job.id, attempts, error)
    store.record_delivery(job.id, notify, state, next_at)
    return state


def deliver_due(store: JobStore, settings, now: float | None = None) -> dict[str, str]:
    """One pass: every due delivery attempted once; {job id: its new notify state}."""
    t = time.time() if now is None else now
    done = {}
    for job in store.due_deliveries(now=t, limit=BATCH):
        claimed = store.claim_delivery(job.id, settings.webhook_timeout_s + CLAIM_MARGIN_S, now=t)
        if claimed is None:  # another deliverer took it
            continue
        try:
            done[job.id] = attempt(store, settings, claimed, now=now)
        except Exception:  # one broken delivery must not stop the others; it is retried once the claim ends
            log.exception("webhook of job %s could not be attempted", job.id)
    return done


def delivery_loop(settings, stop: threading.Event) -> None:
    """Deliver due webhooks every RUNOUT_WEBHOOK_POLL_INTERVAL_S until `stop` is set."""
    from .store_open import open_store

    store = open_store(settings.resolved_store_url, schema=settings.store_schema)
    try:
        while not stop.wait(settings.webhook_poll_interval_s):
            try:
                deliver_due(store, settings)
            except Exception:
                log.exception("webhook delivery pass failed")
    finally:
        store.close()


def start_delivery_thread(settings, stop: threading.Event) -> threading.Thread:
    thread = threading.Thread(target=delivery_loop, args=(settings, stop), name="webhooks", daemon=True)
    thread.start()
    return thread
