"""Downloads racing a DELETE of their ended job (issue 32, item 13): how many answers are
500, 404 and a whole 200, counted over ROUNDS rounds of 20 concurrent downloads of one
published job and one DELETE; an in-process uvicorn on loopback (tests/service helpers).

    python benchmarks/bench_downloads_race.py ROUNDS GET|HEAD     # from the repository root
"""
import json, os, sys, tempfile, threading
from collections import Counter
from pathlib import Path
sys.path.insert(0, str(Path.cwd())); sys.path.insert(0, str(Path.cwd() / "tests" / "service"))
import httpx, service.simulations as _s; print("using", _s.__file__, file=sys.stderr)
from service_support import LiveServer, tiny_request
from service import auth
from service.settings import Settings
sys.path.insert(0, str(Path.cwd()))
from tests.service.test_reliability_downloads import FILES, DOWNLOADS, published

rounds = int(sys.argv[1]); METHOD = sys.argv[2]
seen = Counter()
with tempfile.TemporaryDirectory() as d, LiveServer(Settings(data_dir=Path(d) / ".runout", max_active_jobs_per_tenant=1000)) as server:
    key = auth.issue_key(server.app.state.store, "team-a")
    clients = [server.client(key) for _ in range(DOWNLOADS)]
    with server.client(key) as control:
        for r in range(rounds):
            job = control.post("/v1/simulations", json=tiny_request(seed=r + 1)).json()
            contents = published(server, job["id"])
            url = f"/v1/simulations/{job['id']}"
            targets = [list(FILES)[i % len(FILES)] for i in range(DOWNLOADS)]
            answers = [None] * DOWNLOADS
            start = threading.Barrier(DOWNLOADS + 1)
            def download(i):
                start.wait()
                try:
                    answers[i] = clients[i].request(METHOD, f"{url}/{targets[i]}")
                except httpx.HTTPError as exc:
                    answers[i] = exc
            threads = [threading.Thread(target=download, args=(i,)) for i in range(DOWNLOADS)]
            [t.start() for t in threads]; start.wait(); control.delete(url); [t.join(60) for t in threads]
            for i, a in enumerate(answers):
                if not isinstance(a, httpx.Response):
                    seen["transport error"] += 1
                elif a.status_code == 200 and METHOD == "HEAD":
                    seen["200"] += 1
                elif a.status_code == 200:
                    seen["200 whole" if a.content == contents[FILES[targets[i]]] else "200 partial"] += 1
                else:
                    seen[str(a.status_code)] += 1
print(json.dumps({"method": METHOD, "rounds": rounds, "downloads": rounds * DOWNLOADS, **dict(sorted(seen.items()))}))
