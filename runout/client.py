"""A small Python client for the runout service (httpx), for scripts and design tools.

```python
from runout.client import RunoutClient
with RunoutClient("http://127.0.0.1:8000", api_key) as client:
    job = client.submit(client.preset("paper-mono-a1.1"))
    job = client.wait(job["id"], on_progress=lambda j: print(j["progress"]["fraction"]))
    summary = client.result(job["id"])
    client.download_h5(job["id"], "run.h5")
```
Every non-2xx answer raises a RunoutError subclass carrying the problem+json body.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Callable

import httpx

FINAL_STATES = ("succeeded", "failed", "cancelled")


class RunoutError(Exception):
    """An error answer of the service; `problem` is its RFC 9457 body."""

    def __init__(self, status: int, problem: dict):
        self.status = status
        self.problem = problem
        self.title = problem.get("title", "")
        self.detail = problem.get("detail", "")
        self.errors: list[dict] = problem.get("errors", [])
        super().__init__(f"{status} {self.title}: {self.detail}")


class Unauthorized(RunoutError):
    """401: no key, or a revoked or unknown one."""


class NotFound(RunoutError):
    """404: unknown id, or a job of another tenant."""


class Conflict(RunoutError):
    """409: e.g. a result asked for before the job succeeded (`state` says where it is)."""

    @property
    def state(self) -> str | None:
        return self.problem.get("state")


class PayloadTooLarge(RunoutError):
    """413: the request body is above the service's limit."""


class ValidationFailed(RunoutError):
    """422: the request was refused; `errors` lists the fields and why."""


class RateLimited(RunoutError):
    """429: too many active jobs; retry after `retry_after_s`."""

    def __init__(self, status: int, problem: dict, retry_after_s: float | None):
        super().__init__(status, problem)
        self.retry_after_s = retry_after_s


class ServiceUnavailable(RunoutError):
    """5xx: the service or one of its dependencies failed."""


class JobTimeout(TimeoutError):
    """wait() gave up before the job finished."""


_BY_STATUS = {401: Unauthorized, 404: NotFound, 409: Conflict, 413: PayloadTooLarge, 422: ValidationFailed}


def _raise_for(response: httpx.Response) -> None:
    if response.is_success:
        return
    try:
        problem = response.json()
    except ValueError:
        problem = {"title": response.reason_phrase, "detail": response.text[:500]}
    status = response.status_code
    if status == 429:
        after = response.headers.get("Retry-After")
        raise RateLimited(status, problem, float(after) if after and after.isdigit() else None)
    if status >= 500:
        raise ServiceUnavailable(status, problem)
    raise _BY_STATUS.get(status, RunoutError)(status, problem)


class RunoutClient:
    """Talks to one service with one API key."""

    def __init__(self, base_url: str, api_key: str | None = None, *, timeout_s: float = 30.0,
                 transport: httpx.BaseTransport | None = None):
        headers = {"Authorization": f"Bearer {api_key}"} if api_key else {}
        self.http = httpx.Client(base_url=base_url.rstrip("/"), headers=headers, timeout=timeout_s,
                                 transport=transport)

    def __enter__(self) -> "RunoutClient":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self.http.close()

    def _json(self, method: str, path: str, **kwargs) -> Any:
        response = self.http.request(method, path, **kwargs)
        _raise_for(response)
        return response.json()

    # -- jobs --------------------------------------------------------------------------
    def submit(self, request: Any, idempotency_key: str | None = None) -> dict:
        """Queue a simulation (a SimulationRequest or its JSON dict); the job resource."""
        body = request.as_json() if hasattr(request, "as_json") else request
        headers = {"Idempotency-Key": idempotency_key} if idempotency_key else {}
        return self._json("POST", "/v1/simulations", json=body, headers=headers)

    def get(self, job_id: str) -> dict:
        return self._json("GET", f"/v1/simulations/{job_id}")

    def list_simulations(self, state: str | None = None, limit: int = 20, cursor: str | None = None) -> dict:
        params = {"limit": limit, **({"state": state} if state else {}), **({"cursor": cursor} if cursor else {})}
        return self._json("GET", "/v1/simulations", params=params)

    def wait(self, job_id: str, on_progress: Callable[[dict], None] | None = None,
             timeout_s: float | None = None, poll_s: float = 0.5) -> dict:
        """Poll until the job is succeeded, failed or cancelled; the final job resource."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while True:
            job = self.get(job_id)
            if on_progress is not None:
                on_progress(job)
            if job["state"] in FINAL_STATES:
                return job
            if deadline is not None and time.monotonic() > deadline:
                raise JobTimeout(f"job {job_id} still {job['state']} after {timeout_s} s")
            time.sleep(poll_s)

    def cancel(self, job_id: str) -> dict | None:
        """DELETE: a queued or running job is cancelled (its resource); an ended one is
        removed with its files (None; the id is unknown from then on)."""
        response = self.http.request("DELETE", f"/v1/simulations/{job_id}")
        _raise_for(response)
        return None if response.status_code == 204 else response.json()

    delete = cancel

    # -- results -----------------------------------------------------------------------
    def result(self, job_id: str) -> dict:
        """result.json of a succeeded job (Conflict before that)."""
        return self._json("GET", f"/v1/simulations/{job_id}/result")

    def _download(self, path: str, target: str | Path) -> Path:
        target = Path(target)
        target.parent.mkdir(parents=True, exist_ok=True)
        partial = target.with_name(target.name + ".part")
        with self.http.stream("GET", path) as response:
            if not response.is_success:
                response.read()
                _raise_for(response)
            with open(partial, "wb") as f:
                for chunk in response.iter_bytes():
                    f.write(chunk)
        partial.replace(target)
        return target

    def download_h5(self, job_id: str, path: str | Path) -> Path:
        """Stream result.h5 to `path` (written whole or not at all)."""
        return self._download(f"/v1/simulations/{job_id}/result.h5", path)

    def download_plot(self, job_id: str, name: str, path: str | Path) -> Path:
        return self._download(f"/v1/simulations/{job_id}/plots/{name}.png", path)

    # -- presets -----------------------------------------------------------------------
    def presets(self) -> list[dict]:
        return self._json("GET", "/v1/presets")["items"]

    def preset(self, name: str) -> dict:
        """A built-in scene as a request body (submit it unchanged or edit it)."""
        return self._json("GET", f"/v1/presets/{name}")
