"""`runout keys create|revoke|list` as a user runs them, and the local key of `serve`."""

from __future__ import annotations

import subprocess
import sys

from service_support import REPO, ServiceProcesses, service_env

from service import auth
from service.keys_cli import ensure_local_key, store_for
from service.settings import Settings


def runout(*args, data_dir):
    return subprocess.run([sys.executable, "-m", "runout.interfaces.cli", *args], cwd=REPO, env=service_env(data_dir),
                          capture_output=True, text=True, timeout=120)


def tenant_of(settings, key):
    store = store_for(settings)
    try:
        return auth.tenant_of(store, f"Bearer {key}", allow_anonymous=False)
    finally:
        store.close()


def test_create_prints_the_key_alone_on_its_last_line_and_revoke_disables_it(tmp_path):
    data_dir = tmp_path / ".runout"
    settings = Settings(data_dir=data_dir)
    created = runout("keys", "create", "team-a", data_dir=data_dir)
    assert created.returncode == 0, created.stderr
    key = created.stdout.strip().splitlines()[-1]
    assert auth.KEY_PATTERN.fullmatch(key)
    assert tenant_of(settings, key) == "team-a"
    listing = runout("keys", "list", data_dir=data_dir)
    key_id = key.split("_")[1]
    assert key_id in listing.stdout and key not in listing.stdout  # ids, never keys
    assert runout("keys", "revoke", key_id, data_dir=data_dir).returncode == 0
    assert tenant_of(settings, key) is None
    assert runout("keys", "revoke", key_id, data_dir=data_dir).returncode == 1  # nothing left to revoke


def test_revoke_by_the_whole_key(tmp_path):
    data_dir = tmp_path / ".runout"
    key = runout("keys", "create", "team-b", data_dir=data_dir).stdout.strip().splitlines()[-1]
    assert runout("keys", "revoke", key, data_dir=data_dir).returncode == 0
    assert tenant_of(Settings(data_dir=data_dir), key) is None


def test_only_the_hash_is_stored(tmp_path):
    settings = Settings(data_dir=tmp_path / ".runout")
    key = runout("keys", "create", "team-c", data_dir=settings.data_dir).stdout.strip().splitlines()[-1]
    stored = b"".join(p.read_bytes() for p in settings.data_dir.glob("jobs.sqlite3*"))
    secret = key.split("_", 2)[2]  # rk_<id>_<secret>; the secret itself may contain "_"
    assert key.encode() not in stored and secret.encode() not in stored
    assert auth.hash_key(key).encode() in stored


def test_local_key_is_created_once_and_replaced_when_revoked(tmp_path):
    settings = Settings(data_dir=tmp_path / ".runout")
    key, created = ensure_local_key(settings)
    assert created and tenant_of(settings, key) == "local"
    assert ensure_local_key(settings) == (key, False)
    store = store_for(settings)
    auth.revoke(store, key)
    store.close()
    new_key, created_again = ensure_local_key(settings)
    assert created_again and new_key != key and tenant_of(settings, new_key) == "local"


def test_bad_tenant_names_are_refused(tmp_path):
    result = runout("keys", "create", "../etc", data_dir=tmp_path / ".runout")
    assert result.returncode != 0 and "tenant must match" in result.stderr


def test_serve_prints_the_local_key_only_when_it_creates_it(tmp_path):
    """A real `runout serve`, started twice: the key reaches the terminal (and logs) once."""
    service = ServiceProcesses(tmp_path / ".runout", serve_args=["--no-worker"])
    outputs = []
    for _ in range(2):
        before = service.log.stat().st_size if service.log.exists() else 0
        try:
            service.start()
        finally:
            service.stop()
        outputs.append(service.log.read_bytes()[before:].decode(errors="replace"))
    first, second = outputs
    key, key_file = service.key, str(service.data_dir / "local-api-key")
    assert f"API key: {key}" in first and "created a local API key" in first
    secret = key.split("_", 2)[2]  # rk_<id>_<secret>; the secret itself may contain "_"
    assert key not in second and secret not in second
    assert f"local API key (tenant 'local'): in {key_file}" in second
    assert f"$(cat {key_file})" in second
