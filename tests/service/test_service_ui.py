"""`GET /ui` (service/ui.py, service/static): the static page and its headers, then the page
itself in a real browser (Debian's chromium + chromedriver through selenium) against a real
`runout serve` whose local runner really runs the job the page submits.

The browser test is skipped, saying why, where chromium, chromedriver or selenium is missing
(`.ci/run` installs them). RUNOUT_UI_SCREENSHOT=path saves a screenshot of the finished page
(and path-parents of the page with a sweep listed and a job opened).
"""

from __future__ import annotations

import fnmatch
import json
import os
import re
import shutil
import tempfile
import time
import tomllib
from importlib import resources

import pytest
from service_support import (REPO, LiveServer, ServiceProcesses, medium_request, tiny_equipment_request, tiny_request,
                             wait_until)

from service.settings import Settings
from service.ui import CONTENT_SECURITY_POLICY

STATIC = ("ui.html", "ui.js", "ui.css")


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    with LiveServer(Settings(data_dir=tmp_path_factory.mktemp("ui") / ".runout")) as server:
        yield server


def test_the_page_needs_no_key_and_serves_only_static_files_under_a_self_only_policy(live):
    with live.client() as anonymous:
        for path, media in (("/ui", "text/html"), ("/ui/ui.js", "text/javascript"), ("/ui/ui.css", "text/css")):
            response = anonymous.get(path)
            assert response.status_code == 200, (path, response.text)
            assert response.headers["content-type"].startswith(media)
            assert response.headers["content-security-policy"] == CONTENT_SECURITY_POLICY
            assert response.headers["x-content-type-options"] == "nosniff"
        assert anonymous.head("/ui").status_code == 200
        assert anonymous.get("/v1/simulations").status_code == 401  # the page has no privileges of its own
    policy = dict(part.strip().split(" ", 1) for part in CONTENT_SECURITY_POLICY.split(";"))
    assert policy["default-src"] == policy["script-src"] == policy["connect-src"] == "'self'"
    assert policy["img-src"] == "'self' blob:"  # the plots, fetched with the key
    assert policy["frame-ancestors"] == "'none'"


def test_the_page_has_no_inline_script_or_style_and_loads_only_its_own_files():
    html = resources.files("service").joinpath("static", "ui.html").read_text()
    assert re.findall(r"<script[^>]*>", html) == ['<script src="/ui/ui.js" defer>']
    assert "<style" not in html and " style=" not in html
    assert not re.search(r"<[^>]+\son[a-z]+\s*=", html)  # no inline event handlers
    assert not re.search(r"(src|href)=\"(https?:)?//", html)  # nothing from elsewhere
    js = resources.files("service").joinpath("static", "ui.js").read_text()
    assert ".innerHTML" not in js and "eval(" not in js
    assert "localStorage" not in js and "sessionStorage" in js  # the key lives for the browser session only


def test_the_static_files_ship_in_the_package():
    for name in STATIC:
        assert resources.files("service").joinpath("static", name).is_file(), name
    patterns = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["service"]
    assert all(any(fnmatch.fnmatch(f"static/{name}", p) for p in patterns) for name in STATIC), patterns


def test_the_page_is_outside_the_api_schema_and_its_strict_query_rules(live):
    with live.client() as anonymous:
        assert anonymous.get("/ui", params={"job": "x", "utm_source": "mail"}).status_code == 200
        paths = anonymous.get("/openapi.json").json()["paths"]
    assert not [p for p in paths if p.startswith("/ui")]


def test_the_estimate_the_page_shows_is_a_submissions_cost_and_refusal_with_nothing_queued(live):
    """POST /v1/estimates (service/estimates.py), what the design form shows before submitting:
    the cost a job of the body would carry and the limits, or the 422 a submission would get
    (the field named; "Job too large" with its estimate); a material card is resolved as on
    submission; nothing is stored; a key is needed."""
    from api_schemas import SimulationRequest
    from service import auth, cost

    key = auth.issue_key(live.app.state.store, "team-ui")
    with live.client(key) as client, live.client() as anonymous:
        answer = client.post("/v1/estimates", json=tiny_request())
        assert answer.status_code == 200, answer.text
        settings = live.app.state.settings
        assert answer.json()["cost"] == json.loads(json.dumps(
            cost.estimate(SimulationRequest.model_validate(tiny_request()), settings).as_dict()))
        assert answer.json()["limits"]["max_end_time_s"] == settings.max_end_time_s

        long = tiny_request(end_time_s=settings.max_end_time_s + 20)
        problem = client.post("/v1/estimates", json=long).json()
        assert problem["title"] == "Job too large" and problem["estimate"]["particles"] == 30
        assert [e["field"] for e in problem["errors"]] == ["run.end_time_s"]
        bouncy = tiny_request()
        bouncy["scene"]["contact"] = {"model": "hertz_mindlin", "hertz_mindlin": {
            "young_modulus_pa": 5e6, "poisson_ratio": 0.3, "restitution": 1.5, "sliding_friction": 0.5}}
        problem = client.post("/v1/estimates", json=bouncy).json()
        assert [e["field"] for e in problem["errors"]] == ["scene.contact.hertz_mindlin.restitution"]

        card = client.post("/v1/materials", json={"name": "sand", "density_kg_m3": 2650}).json()
        named = tiny_request()
        named["scene"]["material"] = {"ref": card["id"]}
        assert client.post("/v1/estimates", json=named).status_code == 200
        named["scene"]["material"] = {"ref": "00000000-0000-4000-8000-000000000000"}
        problem = client.post("/v1/estimates", json=named).json()
        assert [e["field"] for e in problem["errors"]] == ["scene.material.ref"]

        assert client.get("/v1/simulations").json()["items"] == []  # nothing stored or queued
        assert anonymous.post("/v1/estimates", json=tiny_request()).status_code == 401
        operation = anonymous.get("/openapi.json").json()["paths"]["/v1/estimates"]["post"]
        assert operation["responses"]["200"]["content"]["application/json"]["schema"]["$ref"].endswith("/Estimate")


# ---- in a real browser ------------------------------------------------------------------------

CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--disable-dev-shm-usage", "--window-size=1400,1000")


def browser_missing() -> str | None:
    missing = [name for name in ("chromium", "chromedriver") if shutil.which(name) is None]
    try:
        import selenium  # noqa: F401
    except ImportError:
        missing.append("selenium (pip install -e '.[test]')")
    if missing:
        return ("no browser for the /ui test: " + ", ".join(missing) + " not found "
                "(apt-get install chromium chromium-driver; .ci/run installs them)")
    return None


@pytest.fixture
def browser(tmp_path):
    reason = browser_missing()
    if reason:
        pytest.skip(reason)
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    profile = tempfile.mkdtemp(prefix="chromium-profile-", dir=tmp_path)
    options = webdriver.ChromeOptions()
    options.binary_location = shutil.which("chromium")
    for flag in CHROMIUM_FLAGS:
        options.add_argument(flag)
    options.add_argument(f"--user-data-dir={profile}")
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(executable_path=shutil.which("chromedriver")), options=options)
    driver.set_page_load_timeout(30)
    try:
        yield driver
    finally:
        driver.quit()


@pytest.fixture(scope="module")
def service(tmp_path_factory):
    if browser_missing():
        pytest.skip(browser_missing())
    processes = ServiceProcesses(tmp_path_factory.mktemp("ui-e2e") / ".runout").start()
    yield processes
    processes.stop()


def text_of(driver, css: str) -> str:
    """The rendered text of the first match, read in one script call (the job rows are
    re-rendered every second, so a found element may be gone by the time it is read)."""
    return driver.execute_script("const e = document.querySelector(arguments[0]); return e ? e.innerText : ''", css)


def severe_console_errors(driver, expected: tuple[str, ...] = ()) -> list[str]:
    """Script errors and blocked loads (a CSP violation is one); the browser also logs each
    non-2xx fetch, `expected` are those the test provoked."""
    return [e["message"] for e in driver.get_log("browser") if e["level"] == "SEVERE"
            and "favicon" not in e["message"] and not any(x in e["message"] for x in expected)]


@pytest.mark.slow
def test_a_person_pastes_a_key_submits_a_preset_watches_it_finish_and_opens_it(service, browser):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import Select

    driver = browser
    driver.get(f"{service.url}/ui")
    wait_until(lambda: "API key" in text_of(driver, "#message"), 15, what="the page asking for a key")

    driver.find_element(By.ID, "key").send_keys(service.key)
    driver.find_element(By.ID, "key-use").click()
    assert driver.execute_script("return sessionStorage.getItem('runout.apiKey')") == service.key
    assert driver.execute_script("return localStorage.length") == 0
    wait_until(lambda: len(Select(driver.find_element(By.ID, "preset")).options) >= 4, 15, what="the presets")
    wait_until(lambda: driver.find_element(By.ID, "end-time").get_attribute("value"), 15, what="a preset's fields")
    preset = json.loads(driver.find_element(By.ID, "body").get_attribute("value"))
    assert preset["scene"] and float(driver.find_element(By.ID, "end-time").get_attribute("value")) \
        == preset["run"]["end_time_s"]

    # a preset runs minutes; the tiny scene a second: paste it as the body, then edit the fields
    driver.find_element(By.CSS_SELECTOR, "details summary").click()
    driver.execute_script("const b = document.getElementById('body'); b.value = arguments[0];"
                          "b.dispatchEvent(new Event('change'));", json.dumps(tiny_request()))
    # a refused request: the API's problem details, field by field, in the page
    box = driver.find_element(By.ID, "end-time")
    box.clear()
    box.send_keys("0.01")  # below run.output_interval_s
    driver.find_element(By.ID, "submit").click()
    wait_until(lambda: "error" in (driver.find_element(By.ID, "submit-message").get_attribute("class") or ""),
               15, what="the refusal")
    refusal = text_of(driver, "#submit-message")
    assert "output_interval_s" in refusal, refusal
    assert not driver.find_elements(By.CSS_SELECTOR, "#jobs tbody tr")

    for field, value in (("end-time", "0.2"), ("seed", "7"), ("seeds", "8")):
        box = driver.find_element(By.ID, field)
        box.clear()
        box.send_keys(value)
    driver.find_element(By.ID, "submit").click()
    wait_until(lambda: "submitted" in text_of(driver, "#submit-message") or "error" in
               (driver.find_element(By.ID, "submit-message").get_attribute("class") or ""), 15, what="the submission")
    assert "submitted" in text_of(driver, "#submit-message"), text_of(driver, "#submit-message")

    rows = driver.find_elements(By.CSS_SELECTOR, "#jobs tbody tr")
    assert len(rows) == 1
    job_id = rows[0].get_attribute("data-id")

    # live progress: the row goes to succeeded without a reload (polled every second)
    states = set()

    def finished():
        state = driver.execute_script(
            "const r = document.querySelector(`#jobs tr[data-id='${arguments[0]}']`); return r && r.dataset.state", job_id)
        states.add(state)
        return state in ("succeeded", "failed", "cancelled") and state

    assert wait_until(finished, 240, 0.2, what="the job to end in the page") == "succeeded", \
        service.log.read_text()[-3000:]
    assert states & {"queued", "running"}, states

    # the job was opened on submit; its figures and plots appear once it has succeeded
    wait_until(lambda: text_of(driver, "[data-figure=cost]"), 30, what="the key figures")
    with service.client() as client:
        result = client.result(job_id)
    runout = text_of(driver, "[data-figure=runout]")
    final = float(f"{result['runout']['final_m']:.4g}")  # as the page writes it (4 significant digits)
    assert f"{final:g} m" in runout, runout
    assert "seed spread" in runout and "±" in runout, runout  # seeds 7 and 8: an ensemble's error estimate
    assert "m/s" in text_of(driver, "[data-figure=peak-vy]") and "m/s" in text_of(driver, "[data-figure=peak-vz]")
    cost = text_of(driver, "[data-figure=cost]")
    assert "wall" in cost and f"{result['cost']['particle_steps']:,} particle-steps" in cost, cost

    def plots_loaded():
        return driver.execute_script(
            "const imgs = [...document.querySelectorAll('#plots img')];"
            "return imgs.length > 0 && imgs.every(i => i.complete && i.naturalWidth > 0"
            " && i.src.startsWith('blob:')) && imgs.length")

    assert wait_until(plots_loaded, 30, what="the plots as blob: images")
    downloads = [a.text for a in driver.find_elements(By.CSS_SELECTOR, "#downloads a")]
    with service.client() as client:
        paraview = ["paraview.zip"] if client.get(job_id)["links"].get("paraview_zip") else []
    assert downloads == ["result.json", "result.h5", "runout.csv", "peaks.csv", *paraview]
    # a download fetches with the key: the same bytes as the API gives
    fetched = driver.execute_async_script(
        "const done = arguments[arguments.length - 1];"
        "fetch(arguments[0], {headers: {Authorization: 'Bearer ' + sessionStorage.getItem('runout.apiKey')}})"
        ".then(r => r.text()).then(done, e => done('error ' + e));",
        f"/v1/simulations/{job_id}/runout.csv")
    assert fetched.startswith("time_s,runout_m"), fetched[:200]
    driver.find_element(By.CSS_SELECTOR, "#downloads a[data-path$='runout.csv']").click()
    time.sleep(0.5)
    assert not text_of(driver, "#message").startswith("Could not"), text_of(driver, "#message")

    # nothing the policy blocked, no script errors
    errors = severe_console_errors(driver, expected=("/v1/simulations - Failed to load resource: the server "
                                                     "responded with a status of 422",))
    assert not errors, errors
    if os.environ.get("RUNOUT_UI_SCREENSHOT"):
        driver.save_screenshot(os.environ["RUNOUT_UI_SCREENSHOT"])

    # the key is the session's only: a new session (tab storage cleared) has none
    driver.execute_script("sessionStorage.clear()")
    driver.refresh()
    wait_until(lambda: "API key" in text_of(driver, "#message"), 15, what="the page asking for a key again")


@pytest.mark.slow
def test_the_page_lists_a_sweep_below_the_jobs_until_it_ends_and_fetches_its_result(service, browser):
    """Studies, sweeps, calibrations and predictions are listed too (service/parents.py): a
    sweep submitted through the client after the page opened appears without a reload, goes
    to succeeded with its runs counted, and its sweep.json link fetches what the API gives."""
    from selenium.webdriver.common.by import By

    driver = browser
    driver.get(f"{service.url}/ui")
    driver.find_element(By.ID, "key").send_keys(service.key)
    driver.find_element(By.ID, "key-use").click()
    wait_until(lambda: driver.find_element(By.ID, "parents-empty").is_displayed(), 15, what="no parents yet")

    body = {"scene": tiny_request(end_time_s=0.1), "seeds": [1],
            "parameters": [{"path": "scene.contact.tangential.friction", "values": [0.3, 0.6]}]}
    with service.client() as client:
        sweep = client.submit_sweep(body)
    row = f"#parents tr[data-id='{sweep['id']}']"

    def ended():
        state = driver.execute_script("const r = document.querySelector(arguments[0]); return r && r.dataset.state", row)
        return state in ("succeeded", "failed", "cancelled") and state

    assert wait_until(ended, 240, 0.2, what="the sweep to end in the page") == "succeeded", \
        service.log.read_text()[-3000:]
    assert driver.execute_script("return document.querySelector(arguments[0]).dataset.kind", row) == "sweep"
    assert text_of(driver, f"{row} td.progress").strip() == "2/2 runs"
    assert text_of(driver, f"{row} td:nth-child(2)").split() == ["sweep", sweep["id"][:8]]
    assert not driver.find_element(By.ID, "parents-empty").is_displayed()
    links = {a.text: a.get_attribute("data-path") for a in driver.find_elements(By.CSS_SELECTOR, f"{row} td.results a")}
    assert links["sweep.json"] == f"/v1/sweeps/{sweep['id']}/result", links
    fetched = driver.execute_async_script(
        "const done = arguments[arguments.length - 1];"
        "fetch(arguments[0], {headers: {Authorization: 'Bearer ' + sessionStorage.getItem('runout.apiKey')}})"
        ".then(r => r.json()).then(done, e => done('error ' + e));", links["sweep.json"])
    with service.client() as client:
        assert fetched == client.sweep_result(sweep["id"])
    driver.find_element(By.CSS_SELECTOR, f"{row} td.results a[data-path$='/result']").click()
    time.sleep(0.5)
    assert not text_of(driver, "#message").startswith("Could not"), text_of(driver, "#message")
    assert not severe_console_errors(driver)
    # a failed parent's error, as its row shows it: the problem's title and detail, not raw JSON
    shown = driver.execute_script("return [errorText(arguments[0]), errorText('lost'), errorText({a: 1})]",
                                  {"type": "urn:x", "title": "Run failed", "detail": "energy grew", "reason": "energy"})
    assert shown == ["Run failed: energy grew (energy)", "lost", '{"a":1}']
    if os.environ.get("RUNOUT_UI_SCREENSHOT"):  # with the earlier test's job opened beside the sweep
        driver.find_element(By.CSS_SELECTOR, "#jobs tbody tr").click()
        wait_until(lambda: driver.execute_script("const i = [...document.querySelectorAll('#plots img')];"
                                                 "return i.length > 0 && i.every(x => x.complete && x.naturalWidth)"),
                   30, what="the opened job's plots")
        root, ext = os.path.splitext(os.environ["RUNOUT_UI_SCREENSHOT"])
        driver.save_screenshot(f"{root}-parents{ext}")


@pytest.mark.slow
def test_an_equipment_job_shows_its_own_figures_their_errors_and_every_warning(service, browser):
    """issue 27 and 31: a scene kind's answer in the page: the mass flow through each plane
    with its error (the fit's and the seeds'), the walls' loads, the cost, every warning of
    the result, and only the downloads that exist."""
    from selenium.webdriver.common.by import By

    body = tiny_equipment_request(end_time_s=0.4)
    body["run"]["seeds"] = [2]
    with service.client() as client:
        job = client.submit(body)
        client.wait(job["id"], timeout_s=240)
        result = client.result(job["id"])
    assert result["warnings"], "the tiny bin's soft grains warn; the test needs one to show"
    driver = browser
    driver.get(f"{service.url}/ui")
    driver.find_element(By.ID, "key").send_keys(service.key)
    driver.find_element(By.ID, "key-use").click()
    row = f"#jobs tr[data-id='{job['id']}']"
    wait_until(lambda: text_of(driver, f"{row} td:last-child"), 30, what="the job's answer in its row")
    assert "kg/s (outlet)" in text_of(driver, f"{row} td:last-child")
    driver.find_element(By.CSS_SELECTOR, row).click()
    wait_until(lambda: text_of(driver, "[data-figure=cost]"), 30, what="the job's figures")
    outlet = text_of(driver, "[data-figure=plane-outlet]")
    flow = result["equipment"]["planes"][0]["mass_flow_kg_s"]
    assert f"{float(f'{flow:.3g}'):g} kg/s" in outlet and "(fit)" in outlet and "seed spread, 2 seeds" in outlet, outlet
    assert "N" in text_of(driver, "[data-figure=wall-bottom]")
    shown = [li.text for li in driver.find_elements(By.CSS_SELECTOR, "#job-warnings li")]
    assert shown == result["warnings"]
    assert [a.text for a in driver.find_elements(By.CSS_SELECTOR, "#downloads a")] == ["result.json", "result.h5"]
    assert not severe_console_errors(driver)


@pytest.mark.slow
def test_a_cross_checks_second_opinion_is_shown_with_the_codes_share_and_the_protocols(live, browser):
    """issue 30: a result with run.cross_check shows each observable on the other engine, the
    difference against the seed spread, and its split into the code's share and the release
    protocol's. The block is made by the summary's own cross_check_entry and validated by the
    result model, so the page reads what result.json holds."""
    from api_schemas.result import CrossCheckSummary
    from runout.summary import cross_check_entry

    block = {"engine": "runout", "other_engine": "lammps", "seed": 1, "same_settled_packing": True,
             "definition": "d", "observables": {
                 "runout_m": cross_check_entry(0.3524, 0.3511, 0.0035, 0.3461),  # docs/engines.md's seed 1
                 "front_m": cross_check_entry(0.3601, 0.3555, None)}}  # a result of before: no split
    CrossCheckSummary.model_validate(block)
    driver = browser
    driver.get(f"{live.url}/ui")
    driver.execute_script("renderFigures(arguments[0])", {"runout": {"final_m": 0.3524}, "cost": {}, "warnings": [],
                                                          "cross_check": block})
    runout = text_of(driver, "[data-figure=cross-check-runout_m]")
    assert runout.startswith("0.3511 (this 0.3524, difference +0.0013)") and "within the seed spread" in runout, runout
    assert "the code -0.005 (beyond the seed spread)" in runout and "the release protocol +0.0063" in runout, runout
    front = text_of(driver, "[data-figure=cross-check-front_m]")
    assert "no seed spread to compare" in front and "the code" not in front, front
    assert "runout_m on lammps" in text_of(driver, "#job-figures")
    assert not severe_console_errors(driver)


@pytest.mark.slow
def test_a_heaps_figures_show_its_edge_and_a_result_from_before_the_edge_shows_none(live, browser):
    """A cylinder_lift's figures: the 95 % radius and the deposit's edge (what Lube et al. 2004
    measure) side by side; a result made before the edge existed shows a dash there."""
    heap = {"angle_of_repose_deg": 21.0, "angle_of_repose_sigma_deg": 0.8, "runout_radius_m": 0.5184,
            "edge_radius_m": 0.5571, "final_height_m": 0.128}
    driver = browser
    driver.get(f"{live.url}/ui")
    render = "renderFigures(arguments[0])"
    driver.execute_script(render, {"scene_kind": "cylinder_lift", "heap": heap, "cost": {}, "warnings": []})
    assert text_of(driver, "[data-figure=edge_radius_m]").startswith("0.557 m"), text_of(driver, "#job-figures")
    assert "deposit's edge" in text_of(driver, "#job-figures")
    assert text_of(driver, "[data-figure=runout_radius_m]").startswith("0.518 m")
    before = {k: v for k, v in heap.items() if k != "edge_radius_m"}
    driver.execute_script(render, {"scene_kind": "cylinder_lift", "heap": before, "cost": {}, "warnings": []})
    assert text_of(driver, "[data-figure=edge_radius_m]").startswith("–")
    assert not severe_console_errors(driver)


@pytest.mark.slow
def test_a_person_cancels_a_running_job_and_a_sweep_from_the_page(service, browser):
    """The opened job's "Cancel this job" and a parent row's "cancel": the run ends
    cancelled (never removed: the page reads the resource again before its DELETE), and the
    button goes once nothing is left to cancel."""
    from selenium.webdriver.common.by import By

    with service.client() as client:
        job = client.submit(medium_request(end_time_s=30.0))
        sweep = client.submit_sweep({"scene": medium_request(end_time_s=30.0), "seeds": [1],
                                     "parameters": [{"path": "scene.contact.tangential.friction",
                                                     "values": [0.3, 0.6]}]})
        driver = browser
        driver.get(f"{service.url}/ui")
        driver.find_element(By.ID, "key").send_keys(service.key)
        driver.find_element(By.ID, "key-use").click()

        def state_of(css):
            return driver.execute_script("const r = document.querySelector(arguments[0]); return r && r.dataset.state", css)

        wait_until(lambda: state_of(f"#jobs tr[data-id='{job['id']}']") == "running", 120, 0.2, what="the job running")
        driver.find_element(By.CSS_SELECTOR, f"#jobs tr[data-id='{job['id']}']").click()
        wait_until(lambda: driver.find_element(By.ID, "job-cancel").is_displayed(), 15, what="the cancel button")
        driver.find_element(By.ID, "job-cancel").click()
        wait_until(lambda: state_of(f"#jobs tr[data-id='{job['id']}']") == "cancelled", 60, 0.2, what="the job cancelled")
        wait_until(lambda: not driver.find_element(By.ID, "job-cancel").is_displayed(), 15, what="the button gone")
        assert client.get(job["id"])["state"] == "cancelled"  # cancelled, not removed

        row = f"#parents tr[data-id='{sweep['id']}']"
        wait_until(lambda: driver.find_elements(By.CSS_SELECTOR, f"{row} button.cancel"), 60, 0.2,
                   what="the sweep's cancel button")
        driver.find_element(By.CSS_SELECTOR, f"{row} button.cancel").click()
        wait_until(lambda: state_of(row) == "cancelled", 60, 0.2, what="the sweep cancelled")
        assert not driver.find_elements(By.CSS_SELECTOR, f"{row} button.cancel")
        assert client.get_sweep(sweep["id"])["state"] == "cancelled"
        assert "cancel requested" in text_of(driver, "#message") or text_of(driver, "#message") == ""
        assert not severe_console_errors(driver)


# ---- the workbench (issue 31 section 1): the design form, the comparison, the cards --------------

def open_with_key(driver, service) -> None:
    from selenium.webdriver.common.by import By

    driver.get(f"{service.url}/ui")
    driver.find_element(By.ID, "key").send_keys(service.key)
    driver.find_element(By.ID, "key-use").click()


def type_into(driver, element_id: str, value: str) -> None:
    """What a person types: the field cleared, the keys sent (input events fire as they go)."""
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    box = driver.find_element(By.ID, element_id)
    box.send_keys(Keys.CONTROL, "a")
    box.send_keys(Keys.DELETE)
    box.send_keys(value)


def choose(driver, element_id: str, value: str) -> None:
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import Select

    Select(driver.find_element(By.ID, element_id)).select_by_value(value)


def shown_body(driver) -> dict:
    return json.loads(text_of(driver, "#d-body"))


def estimate_of_the_shown_body(driver) -> str | None:
    """"ok" or "refused" once the estimate shown is the service's answer for the body shown."""
    state, body = driver.execute_script("const b = document.getElementById('d-estimate');"
                                        "return [b.dataset.state, b.dataset.body || null]")
    return state if state != "pending" and body is not None and json.loads(body) == shown_body(driver) else None


def job_ids(client) -> set[str]:
    return {j["id"] for j in client.http.get("/v1/simulations", params={"limit": 100}).json()["items"]}


def job_ended(driver, job_id: str):
    state = driver.execute_script(
        "const r = document.querySelector(`#jobs tr[data-id='${arguments[0]}']`); return r && r.dataset.state", job_id)
    return state in ("succeeded", "failed", "cancelled") and state


@pytest.mark.slow
def test_a_designer_builds_a_case_in_the_form_sees_its_cost_and_a_refusal_by_field_and_runs_it(service, browser):
    """The form in a designer's terms builds the request body it shows; the service's estimate
    (POST /v1/estimates) is shown before anything is submitted; a value out of range is
    refused beside its own input, on the estimate and on submit, and nothing is queued; the
    body sent is the body shown, and the job it creates runs and shows its run-out."""
    from selenium.webdriver.common.by import By

    driver = browser
    open_with_key(driver, service)
    wait_until(lambda: text_of(driver, "[data-estimate=time]"), 20, what="the estimate of the form's defaults")
    with service.client() as client:
        before = job_ids(client)

    # a tiny column of the designer's material: Hertz-Mindlin from E, nu, e, mu_s, mu_r; a sieve table
    type_into(driver, "d-amount", "30")
    type_into(driver, "d-end-time", "0.1")
    choose(driver, "d-modulus-kind", "G")  # a shear modulus, sent as E = 2 G (1 + nu)
    type_into(driver, "d-modulus", "2e6")
    type_into(driver, "d-wall-friction", "0.3")
    type_into(driver, "d-labels", "project=ui-test, stage=design")
    body = shown_body(driver)
    law = body["scene"]["contact"]["hertz_mindlin"]
    assert body["scene"]["contact"]["model"] == "hertz_mindlin"
    assert law["young_modulus_pa"] == pytest.approx(2 * 2e6 * 1.3) and law["poisson_ratio"] == 0.3
    assert law["wall"] == {"sliding_friction": 0.3}  # the blank wall properties are the particles'
    assert body["scene"]["particles"] == {"psd": {"kind": "monodisperse", "radius_m": 0.005}, "count": 30}
    assert body["run"]["end_time_s"] == 0.1 and body["labels"] == {"project": "ui-test", "stage": "design"}

    # the PSD in a designer's terms: a sieve table in mm and % passing, plotted, sent in the API's units
    choose(driver, "d-psd-kind", "table")
    sent_psd = shown_body(driver)["scene"]["particles"]["psd"]
    assert sent_psd == {"kind": "table", "radius_m": [0.002, 0.003, 0.004, 0.005],
                        "cumulative_fraction": [0.03, 0.4, 0.8, 1.0], "basis": "mass"}
    assert driver.find_elements(By.CSS_SELECTOR, "#d-psd-plot figure[data-plot=psd] path.series")
    choose(driver, "d-psd-kind", "monodisperse")

    # the estimate is the service's, for the body shown
    wait_until(lambda: estimate_of_the_shown_body(driver) == "ok", 20, what="the estimate of the body shown")
    assert "30 particles" in text_of(driver, "[data-estimate=steps]")
    with service.client() as client:
        expected = client.http.post("/v1/estimates", json=shown_body(driver)).json()["cost"]
    assert f"{expected['particle_steps']:,} particle-steps" in text_of(driver, "[data-estimate=steps]")

    # a restitution above 1: refused beside its input before submitting, and on submit
    type_into(driver, "d-restitution", "1.5")
    field = "scene.contact.hertz_mindlin.restitution"
    note = f"#design-form .field-error[data-field='{field}']"
    wait_until(lambda: text_of(driver, note), 20, what="the refusal beside the restitution")
    assert driver.find_element(By.ID, "d-restitution").get_attribute("aria-invalid") == "true"
    assert driver.execute_script("return arguments[0].previousElementSibling.id",
                                 driver.find_element(By.CSS_SELECTOR, note)) == "d-restitution"
    driver.find_element(By.ID, "d-submit").click()
    wait_until(lambda: "refused" in text_of(driver, "#d-submit-message"), 15, what="the refused submission")
    assert field in text_of(driver, "#d-problems") and "1" in text_of(driver, note)
    with service.client() as client:
        assert job_ids(client) == before  # nothing queued

    # put right, submitted: the body sent is the one shown
    type_into(driver, "d-restitution", "0.5")
    wait_until(lambda: not driver.find_elements(By.CSS_SELECTOR, note), 20, what="the refusal gone")
    driver.execute_script(
        "window.sentBodies = []; const f = window.fetch;"
        "window.fetch = (url, options) => { if (options && options.method === 'POST' && String(url) === '/v1/simulations')"
        " window.sentBodies.push(options.body); return f(url, options); };")
    shown = shown_body(driver)
    driver.find_element(By.ID, "d-submit").click()
    wait_until(lambda: "submitted" in text_of(driver, "#d-submit-message") or "refused" in
               text_of(driver, "#d-submit-message"), 15, what="the submission")
    assert "submitted" in text_of(driver, "#d-submit-message"), text_of(driver, "#d-problems")
    sent = driver.execute_script("return window.sentBodies")
    assert len(sent) == 1 and json.loads(sent[0]) == shown == shown_body(driver)
    job_id = driver.execute_script("return openId")
    assert wait_until(lambda: job_ended(driver, job_id), 240, 0.2, what="the designed job to end") == "succeeded", \
        service.log_tail()
    wait_until(lambda: text_of(driver, "[data-figure=runout]"), 30, what="its run-out")
    with service.client() as client:
        result = client.result(job_id)
        job = client.get(job_id)
    final = float(f"{result['runout']['final_m']:.4g}")
    assert f"{final:g} m" in text_of(driver, "[data-figure=runout]")
    # 0.1 s after the release the deposit is still moving: said beside the run-out it qualifies
    moving = [w for w in result["warnings"] if "still moving" in w]
    assert moving and f"⚠ {moving[0]}" in text_of(driver, "[data-figure=runout]")
    stored = result["request"]["scene"]
    assert stored["particles"]["count"] == 30 and stored["contact"]["hertz_mindlin"]["restitution"] == 0.5
    assert stored["contact"]["hertz_mindlin"]["young_modulus_pa"] == pytest.approx(5.2e6)
    assert job["labels"] == {"project": "ui-test", "stage": "design"}
    assert "project=ui-test" in text_of(driver, "#job-labels")
    # the labels edited after the run: PATCH /v1/simulations/{id}, the list's row follows
    type_into(driver, "job-labels-input", "project=ui-test, stage=built")
    driver.find_element(By.ID, "job-labels-save").click()
    wait_until(lambda: text_of(driver, "#job-labels-message") == "saved", 20, what="the labels saved")
    with service.client() as client:
        assert client.get(job_id)["labels"] == {"project": "ui-test", "stage": "built"}
    assert "stage=built" in text_of(driver, "#job-labels")
    wait_until(lambda: "stage=built" in text_of(driver, f"#jobs tr[data-id='{job_id}']"), 20,
               what="the job's row with its new labels")
    assert not severe_console_errors(driver, expected=("/v1/estimates - Failed to load resource: the server responded "
                                                       "with a status of 422", "/v1/simulations - Failed to load resource: "
                                                       "the server responded with a status of 422"))


@pytest.mark.slow
def test_two_finished_jobs_are_compared_curves_figures_and_the_inputs_that_differ(service, browser):
    """Tick two finished jobs, compare: their L(t) and h(y) overlaid (one SVG path each), the
    figures side by side, and the inputs that differ as dotted paths with each job's value."""
    from selenium.webdriver.common.by import By

    bodies = [tiny_request(end_time_s=0.1), tiny_request(end_time_s=0.1)]
    bodies[1]["scene"]["contact"]["tangential"]["friction"] = 0.3
    with service.client() as client:
        jobs = [client.submit(b) for b in bodies]
        for job in jobs:
            client.wait(job["id"], timeout_s=240)
        results = [client.result(job["id"]) for job in jobs]
    driver = browser
    open_with_key(driver, service)
    for job in jobs:
        box = f"#jobs input[data-compare='{job['id']}']"
        wait_until(lambda: driver.find_elements(By.CSS_SELECTOR, box), 30, what="the job's compare box")
        driver.find_element(By.CSS_SELECTOR, box).click()
    assert driver.find_element(By.ID, "compare").is_enabled()
    assert not driver.find_element(By.ID, "job").is_displayed()  # ticking a box does not open the job
    driver.find_element(By.ID, "compare").click()
    wait_until(lambda: driver.find_element(By.ID, "compare-section").is_displayed(), 15, what="the comparison")
    for plot in ("runout", "profile"):
        curves = driver.find_elements(By.CSS_SELECTOR, f"#compare-plots figure[data-plot={plot}] path.series")
        assert [c.get_attribute("data-series") for c in curves] == [j["id"][:8] for j in jobs], plot
        assert all(len(c.get_attribute("d")) > 20 for c in curves)
    runouts = [td.text for td in driver.find_elements(By.CSS_SELECTOR, "#compare-figures tr[data-figure=runout] td")]
    finals = [float(f"{r['runout']['final_m']:.4g}") for r in results]  # as the page writes them
    assert [r.split(" m")[0] for r in runouts] == [f"{f:g}" for f in finals], runouts
    differing = {tr.get_attribute("data-path"): [td.text for td in tr.find_elements(By.CSS_SELECTOR, "td")][1:]
                 for tr in driver.find_elements(By.CSS_SELECTOR, "#compare-diff tbody tr")}
    assert differing == {"scene.contact.tangential.friction": ["0.5", "0.3"]}, differing
    assert not severe_console_errors(driver)


@pytest.mark.slow
def test_material_cards_and_geometries_are_listed_opened_used_and_deleted(service, browser):
    """A card saved from the form and one posted through the API are listed; one opens as
    its JSON, fills the form as `material.ref`, and is deleted (two presses); a geometry is
    listed and deleted the same way."""
    import httpx
    from selenium.webdriver.common.by import By

    headers = {"Authorization": f"Bearer {service.key}"}
    posted = httpx.post(f"{service.url}/v1/materials", headers=headers, timeout=30, json={
        "name": "glass beads", "density_kg_m3": 2500,
        "contact": {"model": "hertz_mindlin", "hertz_mindlin": {"young_modulus_pa": 1e7, "poisson_ratio": 0.25,
                                                                "restitution": 0.8, "sliding_friction": 0.2}}}).json()
    geometry = httpx.post(f"{service.url}/v1/geometries", headers=headers, timeout=30, json={
        "name": "tetrahedron", "units": "mm", "vertices": [[0, 0, 0], [100, 0, 0], [0, 100, 0], [0, 0, 100]],
        "triangles": [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]}).json()
    driver = browser
    open_with_key(driver, service)
    card_row = f"#materials tr[data-id='{posted['id']}']"
    wait_until(lambda: driver.find_elements(By.CSS_SELECTOR, card_row), 20, what="the posted card listed")
    assert "glass beads" in text_of(driver, card_row) and "Hertz-Mindlin" in text_of(driver, card_row)
    assert "4 triangles" in text_of(driver, f"#geometries tr[data-id='{geometry['id']}']")

    # saved from the form: the material entered there, as a card
    type_into(driver, "d-card-name", "dry sand (ui)")
    driver.find_element(By.ID, "d-save-card").click()
    wait_until(lambda: "saved card" in text_of(driver, "#d-card-message"), 20, what="the card saved")
    rows = driver.find_elements(By.CSS_SELECTOR, "#materials tbody tr")
    assert [r.find_element(By.CSS_SELECTOR, "td").text for r in rows][:2] == ["dry sand (ui)", "glass beads"]
    saved_id = rows[0].get_attribute("data-id")
    saved = httpx.get(f"{service.url}/v1/materials/{saved_id}", headers=headers, timeout=30).json()
    assert saved["content"]["contact"]["hertz_mindlin"]["young_modulus_pa"] == 5e6
    assert saved["content"]["psd"] == {"kind": "monodisperse", "radius_m": 0.005}

    # opened, and used in the form: the body names it, and leaves its density and contact law to it
    driver.find_element(By.CSS_SELECTOR, f"{card_row} button.open").click()
    wait_until(lambda: text_of(driver, "#library-open-body"), 15, what="the card opened")
    assert json.loads(text_of(driver, "#library-open-body"))["content"] == posted["content"]
    driver.find_element(By.CSS_SELECTOR, f"{card_row} button.use").click()
    scene = shown_body(driver)["scene"]
    assert scene["material"] == {"ref": posted["id"]} and "contact" not in scene and "psd" in scene["particles"]
    wait_until(lambda: estimate_of_the_shown_body(driver) == "ok", 20, what="the estimate of the case with the card")

    # deleted: two presses, then gone from the list and from the API
    delete = driver.find_element(By.CSS_SELECTOR, f"{card_row} button.delete")
    delete.click()
    assert delete.text == "really delete?" and driver.find_elements(By.CSS_SELECTOR, card_row)
    delete.click()
    wait_until(lambda: not driver.find_elements(By.CSS_SELECTOR, card_row), 15, what="the card gone")
    assert httpx.get(f"{service.url}/v1/materials/{posted['id']}", headers=headers, timeout=30).status_code == 404
    assert not driver.find_element(By.ID, "library-open").is_displayed()
    geometry_row = f"#geometries tr[data-id='{geometry['id']}']"
    for _ in range(2):
        driver.find_element(By.CSS_SELECTOR, f"{geometry_row} button.delete").click()
    wait_until(lambda: not driver.find_elements(By.CSS_SELECTOR, geometry_row), 15, what="the geometry gone")
    assert httpx.get(f"{service.url}/v1/geometries/{geometry['id']}", headers=headers, timeout=30).status_code == 404
    httpx.delete(f"{service.url}/v1/materials/{saved_id}", headers=headers, timeout=30)
    assert not severe_console_errors(driver)


@pytest.mark.slow
def test_a_designer_calibrates_the_case_from_a_measured_runout_watches_it_and_saves_the_card(service, browser):
    """The designed case as the lab test: one unknown with its range, the run-out measured, a
    budget; the calibration's rounds are watched in the page, its posterior shown with its
    intervals (as calibration.json has them), and the calibrated material saved as a card."""
    from selenium.webdriver.common.by import By

    driver = browser
    open_with_key(driver, service)
    wait_until(lambda: estimate_of_the_shown_body(driver) == "ok", 20, what="the estimate of the form's defaults")
    type_into(driver, "d-amount", "30")
    type_into(driver, "d-end-time", "0.08")
    type_into(driver, "d-seeds", "5")  # an ensemble's seeds are the calibration's to choose: left out
    path = "scene.contact.hertz_mindlin.sliding_friction"
    choose(driver, "cal-path-0", path)
    type_into(driver, "cal-max-runs", "10")
    type_into(driver, "cal-confirmation", "2")
    body = json.loads(driver.execute_script("return document.getElementById('cal-body').textContent"))  # folded
    assert body["parameters"] == [{"path": path, "min": 0.2, "max": 0.8, "scale": "linear"}]
    assert body["measurements"] == [{"observable": "runout_m", "value": 0.08, "sigma": 0.01}]
    assert body["budget"] == {"max_runs": 10, "confirmation_runs": 2} and body["seeds_per_point"] == 2
    assert "seeds" not in body["scene"]["run"] and body["scene"]["scene"] == shown_body(driver)["scene"]

    # a budget below the first round: refused, naming it
    type_into(driver, "cal-max-runs", "3")
    driver.find_element(By.ID, "cal-submit").click()
    wait_until(lambda: "refused" in text_of(driver, "#cal-message"), 15, what="the refused calibration")
    assert "budget.max_runs" in text_of(driver, "#cal-problems")
    type_into(driver, "cal-max-runs", "10")
    driver.find_element(By.ID, "cal-submit").click()
    wait_until(lambda: "submitted" in text_of(driver, "#cal-message"), 15, what="the calibration submitted")
    wait_until(lambda: "round 0" in text_of(driver, "#cal-rounds"), 30, what="its first round shown")
    state = wait_until(lambda: driver.execute_script(
        "const s = document.getElementById('cal-watch').dataset.state;"
        "return ['succeeded', 'failed', 'cancelled'].includes(s) && s"), 300, 0.5, what="the calibration to end")
    assert state == "succeeded", (text_of(driver, "#cal-progress"), service.log_tail())
    # round 0's posterior (the resource's `posterior`; shown while running in the played test below)
    row = f"#cal-rounds-posterior tr[data-path='{path}'][data-round='0']"
    assert driver.find_element(By.CSS_SELECTOR, f"{row} svg")  # its intervals drawn within the prior's range
    wait_until(lambda: text_of(driver, f"#cal-posterior tr[data-path='{path}'] td.estimate"), 30,
               what="the posterior shown")
    calibration_id = driver.execute_script("return calibrationId")
    with service.client() as client:
        result = client.calibration_result(calibration_id)
    estimate = result["parameters"][0]
    shown = float(text_of(driver, f"#cal-posterior tr[data-path='{path}'] td.estimate"))
    assert shown == pytest.approx(estimate["estimate"], rel=1e-3)
    # the last round's posterior is the result's: the same fit
    assert float(text_of(driver, f"{row} td.estimate")) == pytest.approx(estimate["estimate"], rel=1e-3)
    assert text_of(driver, f"{row} td.i95") == driver.execute_script(
        "return `${num(arguments[0], 3)} … ${num(arguments[1], 3)}`", *estimate["interval_95"])
    assert "confirmation" in text_of(driver, "#cal-rounds")

    driver.find_element(By.ID, "cal-card-name").clear()
    type_into(driver, "cal-card-name", "calibrated sand (ui)")
    driver.find_element(By.ID, "cal-save-card").click()
    wait_until(lambda: "saved card" in text_of(driver, "#cal-card-message"), 20, what="the calibrated card saved")
    row = driver.find_element(By.CSS_SELECTOR, "#materials tbody tr")
    assert "calibrated sand (ui)" in row.text and f"calibrated ({calibration_id[:8]})" in row.text
    import httpx
    card = httpx.get(f"{service.url}/v1/materials/{row.get_attribute('data-id')}",
                     headers={"Authorization": f"Bearer {service.key}"}, timeout=30).json()
    assert card["content"]["contact"]["hertz_mindlin"]["sliding_friction"] == pytest.approx(estimate["estimate"])
    assert card["provenance"]["calibration_id"] == calibration_id
    assert not severe_console_errors(driver, expected=("/v1/calibrations - Failed to load resource: the server "
                                                       "responded with a status of 422",))


# ---- the workbench's second part (issue 31): equipment walls with a 3-D preview, a sweep's points
# compared, kind results side by side, a joint calibration; against the in-process server (no
# runner: results are played, as the service tests do, and nothing the page submits runs)

TETRAHEDRON_STL = """solid deflector
facet normal 0 0 -1
outer loop
vertex 0 0 0
vertex 0 20 0
vertex 20 0 0
endloop
endfacet
facet normal 0 -1 0
outer loop
vertex 0 0 0
vertex 20 0 0
vertex 0 0 20
endloop
endfacet
facet normal -1 0 0
outer loop
vertex 0 0 0
vertex 0 0 20
vertex 0 20 0
endloop
endfacet
facet normal 0.577 0.577 0.577
outer loop
vertex 20 0 0
vertex 0 20 0
vertex 0 0 20
endloop
endfacet
endsolid deflector
"""


def open_live_with_key(driver, live, tenant: str) -> str:
    from service import auth

    key = auth.issue_key(live.app.state.store, tenant)
    driver.get(f"{live.url}/ui")
    from selenium.webdriver.common.by import By

    driver.find_element(By.ID, "key").send_keys(key)
    driver.find_element(By.ID, "key-use").click()
    return key


def finish_with(live, job_id: str, result: dict) -> None:
    """End a queued job as a worker would, its result.json this one (no engine)."""
    from service_support import play_worker

    play_worker(live, job_id)
    (live.app.state.settings.resolved_artifacts_dir / job_id / "result.json").write_text(json.dumps(result))


def preview(driver) -> dict:
    return driver.execute_script(
        "const c = document.getElementById('d-preview'); const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;"
        "let inked = 0; for (let i = 0; i < d.length; i += 4) if (d[i] < 240 || d[i + 1] < 240 || d[i + 2] < 240) inked += 1;"
        "return {state: c.dataset.state, triangles: Number(c.dataset.triangles), walls: JSON.parse(c.dataset.walls || '{}'),"
        " marks: JSON.parse(c.dataset.marks || '[]'), inked, image: c.toDataURL()}")


@pytest.mark.slow
def test_an_equipment_case_of_primitives_and_an_uploaded_stl_is_previewed_and_sent_by_the_geometrys_id(
        live, browser, tmp_path):
    """The equipment kind in the form: walls of primitives (meshed in the page) and an STL
    uploaded from it (POST /v1/geometries, then the wall names the stored geometry's id, its
    triangles fetched back for the preview); the canvas draws them all and turns when dragged;
    the service's estimate accepts the body."""
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By

    driver = browser
    key = open_live_with_key(driver, live, "team-equipment")
    wait_until(lambda: estimate_of_the_shown_body(driver) == "ok", 20, what="the estimate of the form's defaults")
    choose(driver, "d-kind", "equipment")
    drawn = wait_until(lambda: (p := preview(driver))["state"] == "drawn" and p, 15, what="the preview of the primitives")
    assert drawn["walls"] == {"bin": 128, "bottom": 128, "plug": 64, "tray": 2} and drawn["triangles"] == 322, drawn["walls"]
    assert drawn["inked"] > 2000
    # the fill's footprint and the measuring plane drawn over the walls
    assert drawn["marks"] == [{"name": "fill", "kind": "fill"}, {"name": "outlet", "kind": "plane"}]
    assert "dashed: fill, plane outlet" in text_of(driver, "#d-preview-caption")
    scene = shown_body(driver)["scene"]
    assert scene["kind"] == "equipment" and [w["name"] for w in scene["walls"]] == ["bin", "bottom", "plug", "tray"]
    assert scene["walls"][0] == {"name": "bin", "geometry": {"type": "cylinder", "radius_m": 0.03, "z0_m": 0, "z1_m": 0.15,
                                                             "centre_xy_m": [0, 0]}}
    assert scene["walls"][2]["remove_at_s"] == 0.05 and scene["walls"][1]["geometry"]["hole_m"] == 0.015
    assert scene["fill"] == {"floor_m": 0, "centre_xy_m": [0, 0], "radius_m": 0.03} and scene["sink_z_m"] == -0.15
    assert scene["measuring_planes"] == [{"name": "outlet", "point_m": [0, 0, -0.01], "normal": [0, 0, -1], "radius_m": 0.03}]
    wait_until(lambda: estimate_of_the_shown_body(driver) == "ok", 20, what="the estimate of the equipment")

    # an STL uploaded from the form: stored, then a wall naming it by id
    stl = tmp_path / "deflector.stl"
    stl.write_text(TETRAHEDRON_STL)
    driver.find_element(By.ID, "d-stl-file").send_keys(str(stl))
    choose(driver, "d-stl-units", "mm")
    driver.find_element(By.ID, "d-stl-upload").click()
    wait_until(lambda: "stored" in text_of(driver, "#d-stl-message") or "refused" in text_of(driver, "#d-stl-message"),
               20, what="the upload")
    with live.client(key) as client:
        geometries = client.get("/v1/geometries").json()["items"]
    assert [(g["name"], g["triangle_count"], g["units"]) for g in geometries] == [("deflector", 4, "mm")], \
        text_of(driver, "#d-stl-message")
    geometry_id = geometries[0]["id"]
    offset = "#d-walls fieldset.wall:last-child input[data-field=offset_m]"
    type_into(driver, driver.find_element(By.CSS_SELECTOR, offset).get_attribute("id"), "0, 0, -0.04")
    wall = shown_body(driver)["scene"]["walls"][-1]
    assert wall == {"name": "deflector", "geometry": {"type": "stored", "ref": geometry_id}, "offset_m": [0, 0, -0.04]}
    before = wait_until(lambda: (p := preview(driver))["state"] == "drawn" and p["walls"].get("deflector") == 4 and p, 15,
                        what="the stored mesh in the preview")
    assert before["triangles"] == 326 and before["state"] == "drawn"
    wait_until(lambda: estimate_of_the_shown_body(driver) == "ok", 20, what="the estimate with the stored geometry")
    assert driver.find_elements(By.CSS_SELECTOR, f"#geometries tr[data-id='{geometry_id}']")  # listed in the library

    # dragged, it turns (and the arrow keys turn it too)
    canvas = driver.find_element(By.ID, "d-preview")
    ActionChains(driver).move_to_element(canvas).click_and_hold().move_by_offset(60, 20).release().perform()
    turned = preview(driver)
    assert turned["image"] != before["image"] and turned["triangles"] == 326
    canvas.send_keys("\ue012")  # ArrowLeft
    assert preview(driver)["image"] != turned["image"]
    driver.find_element(By.ID, "d-preview-wire").click()
    assert preview(driver)["state"] == "drawn"

    # a stored geometry picked from the library: one more wall of it
    driver.find_element(By.CSS_SELECTOR, f"#geometries tr[data-id='{geometry_id}'] button.use").click()
    walls = shown_body(driver)["scene"]["walls"]
    assert len(walls) == 6 and walls[-1] == {"name": "deflector-2", "geometry": {"type": "stored", "ref": geometry_id}}
    driver.find_element(By.CSS_SELECTOR, "#d-walls fieldset.wall:last-child button.wall-remove").click()
    assert len(shown_body(driver)["scene"]["walls"]) == 5

    # a wall of a mesh shipped with runout: its name chosen among the page's list, its box previewed
    driver.find_element(By.ID, "d-wall-add").click()
    last = "#d-walls fieldset.wall:last-child"
    choose(driver, driver.find_element(By.CSS_SELECTOR, f"{last} select.wall-type").get_attribute("id"), "builtin")
    names = driver.execute_script(
        "return [...document.querySelectorAll(arguments[0] + ' select.wall-builtin option')].map((o) => o.value)", last)
    assert "silo-chute/chute" in names and "paper-channel/channel" in names, names
    choose(driver, driver.find_element(By.CSS_SELECTOR, f"{last} select.wall-builtin").get_attribute("id"),
           "silo-chute/chute")
    wall = shown_body(driver)["scene"]["walls"][-1]
    assert wall["geometry"] == {"type": "builtin", "name": "silo-chute/chute"}, wall
    boxed = wait_until(lambda: (p := preview(driver))["state"] == "drawn" and {"name": wall["name"], "kind": "bounds"}
                       in p["marks"] and p, 15, what="the shipped mesh's box in the preview")
    assert boxed["walls"][wall["name"]] == 0  # named, not meshed: its bounding box is drawn
    wait_until(lambda: estimate_of_the_shown_body(driver) == "ok", 20, what="the estimate with the shipped mesh")
    driver.find_element(By.CSS_SELECTOR, f"{last} button.wall-remove").click()
    # a pour instead of the fill (the JSON box): its inlet disc drawn, the fill's footprint gone
    driver.execute_script("document.getElementById('d-equipment-extra').closest('details').open = true")
    type_into(driver, "d-equipment-extra", '{"fill": null, "pour": {"centre_m": [0, 0, 0.12], "radius_m": 0.02, '
              '"mass_rate_kg_s": 0.05}}')
    poured = wait_until(lambda: (p := preview(driver))["state"] == "drawn" and p["marks"][0]["kind"] == "inlet" and p, 15,
                        what="the inlet in the preview")
    assert [m["kind"] for m in poured["marks"]] == ["inlet", "plane"]
    type_into(driver, "d-equipment-extra", "")
    # (a vector half typed, "0, 0, -", may be estimated on the way: the service refuses it)
    assert not severe_console_errors(driver, expected=("/v1/estimates - Failed to load resource: the server responded "
                                                       "with a status of 422",))
    if os.environ.get("RUNOUT_UI_SCREENSHOT"):
        driver.find_element(By.ID, "d-preview-wire").click()
        root, ext = os.path.splitext(os.environ["RUNOUT_UI_SCREENSHOT"])
        canvas.screenshot(f"{root}-equipment{ext}")


POINT_CURVE = {"time_s": [0.0, 0.05, 0.1], "y_m": [0.0, 0.05, 0.1, 0.15]}


def point_result(request: dict, final_m: float) -> dict:
    return {"column": {"particle_count": 30, "height_m": 0.02, "aspect_ratio": 0.4},
            "runout": {"final_m": final_m, "time_s": POINT_CURVE["time_s"], "length_m": [0.05, 0.8 * final_m, final_m]},
            "profiles": {"y_m": POINT_CURVE["y_m"], "final_height_m": [0.02, 0.015, 0.005, 0.0]},
            "peaks": {}, "cost": {"wall_time_s": 1.0, "particle_steps": 100}, "warnings": [], "request": request}


def equipment_result(request: dict, flow: float) -> dict:
    return {"scene_kind": "equipment", "request": request,
            "equipment": {"planes": [{"name": "outlet", "mass_flow_kg_s": flow, "mass_flow_sigma_kg_s": 0.0011}],
                          "walls": [{"name": "bin", "mean_force_n": 0.5, "peak_force_n": 1.2}]},
            "accuracy": {"estimates": {"seed_spread": {"seeds": 2, "observables": {"planes.outlet.mass_flow_kg_s": 0.002}}}},
            "cost": {"wall_time_s": 3.0, "particle_steps": 1000},
            "warnings": ["deposit still moving at end_time: not the final deposit"]}


@pytest.mark.slow
def test_a_sweeps_points_are_compared_and_kind_results_side_by_side_with_their_errors(live, browser):
    """A sweep's point runs (GET /v1/sweeps/{id}'s jobs) ticked into the comparison: their
    L(t) and h(y) overlaid, named by their values, the swept input listed as differing; two
    equipment jobs compared by their headline numbers with their errors and warnings."""
    from selenium.webdriver.common.by import By

    from service import auth

    key = auth.issue_key(live.app.state.store, "team-sweep")
    store = live.app.state.store
    with live.client(key) as client:
        sweep = client.post("/v1/sweeps", json={"scene": tiny_request(), "seeds": [1], "parameters": [
            {"path": "scene.contact.tangential.friction", "values": [0.3, 0.6]}]}).json()
        for job, final in zip(sweep["jobs"], (0.12, 0.09)):
            finish_with(live, job["id"], point_result(store.get_job(job["id"]).request, final))
        machines = [client.post("/v1/simulations", json=tiny_equipment_request()).json() for _ in range(2)]
        for job, flow in zip(machines, (0.0123, 0.015)):
            finish_with(live, job["id"], equipment_result(store.get_job(job["id"]).request, flow))
    driver = browser
    driver.get(f"{live.url}/ui")
    driver.find_element(By.ID, "key").send_keys(key)
    driver.find_element(By.ID, "key-use").click()

    row = f"#parents tr[data-id='{sweep['id']}']"
    wait_until(lambda: driver.find_elements(By.CSS_SELECTOR, f"{row} button.points"), 20, what="the sweep's points button")
    driver.find_element(By.CSS_SELECTOR, f"{row} button.points").click()
    wait_until(lambda: driver.find_element(By.ID, "sweep-points").is_displayed(), 10, what="the sweep's points")
    ticks = driver.find_elements(By.CSS_SELECTOR, "#sweep-points-table input[data-point]")
    assert [t.get_attribute("data-point") for t in ticks] == [j["id"] for j in sweep["jobs"]]
    assert all(t.is_selected() for t in ticks)
    driver.find_element(By.ID, "sweep-points-compare").click()
    wait_until(lambda: driver.find_element(By.ID, "compare-section").is_displayed(), 10, what="the comparison")
    wait_until(lambda: driver.find_elements(By.CSS_SELECTOR, "#compare-plots figure[data-plot=runout] path.series"), 10,
               what="the curves")
    for plot in ("runout", "profile"):
        names = [c.get_attribute("data-series") for c in
                 driver.find_elements(By.CSS_SELECTOR, f"#compare-plots figure[data-plot={plot}] path.series")]
        assert names == [f"{sweep['jobs'][0]['id'][:8]} friction=0.3 s1", f"{sweep['jobs'][1]['id'][:8]} friction=0.6 s1"], names
    differing = {tr.get_attribute("data-path"): [td.text for td in tr.find_elements(By.CSS_SELECTOR, "td")][1:]
                 for tr in driver.find_elements(By.CSS_SELECTOR, "#compare-diff tbody tr")}
    assert differing == {"scene.contact.tangential.friction": ["0.3", "0.6"]}, differing
    runouts = [td.text for td in driver.find_elements(By.CSS_SELECTOR, "#compare-figures tr[data-figure=runout] td")]
    assert [r.split(" m")[0] for r in runouts] == ["0.12", "0.09"], runouts
    driver.find_element(By.ID, "sweep-points-close").click()

    # two equipment jobs: their headline numbers with the fit's and the seeds' errors, their warnings
    for job in machines:
        box = f"#jobs input[data-compare='{job['id']}']"
        wait_until(lambda: driver.find_elements(By.CSS_SELECTOR, box), 20, what="the job's compare box")
        driver.find_element(By.CSS_SELECTOR, box).click()
    driver.find_element(By.ID, "compare").click()
    wait_until(lambda: driver.find_elements(By.CSS_SELECTOR, "#compare-figures tr[data-figure=plane-outlet] td"), 10,
               what="the kind's comparison")
    flows = [td.text for td in driver.find_elements(By.CSS_SELECTOR, "#compare-figures tr[data-figure=plane-outlet] td")]
    assert flows[0].startswith("0.0123 kg/s") and flows[1].startswith("0.015 kg/s"), flows
    assert all("± 0.0011 kg/s (fit)" in f and "± 0.002 kg/s (seed spread, 2 seeds)" in f for f in flows), flows
    assert "0.5 N" in text_of(driver, "#compare-figures tr[data-figure=wall-bin]")
    assert "deposit still moving" in text_of(driver, "#compare-figures tr[data-figure=warnings]")
    assert not driver.find_elements(By.CSS_SELECTOR, "#compare-plots path.series")  # L(t), h(y): a column's only
    driver.find_element(By.CSS_SELECTOR, f"#jobs tr[data-id='{machines[0]['id']}']").click()
    wait_until(lambda: text_of(driver, "[data-figure=plane-outlet]"), 15, what="the job's headline")
    assert "± 0.002 kg/s (seed spread, 2 seeds)" in text_of(driver, "[data-figure=plane-outlet]")
    assert [li.text for li in driver.find_elements(By.CSS_SELECTOR, "#job-warnings li")] == \
        ["deposit still moving at end_time: not the final deposit"]
    assert not severe_console_errors(driver)


@pytest.mark.slow
def test_a_running_calibrations_posterior_is_shown_round_by_round_as_its_rounds_end(live, browser):
    """The calibration resource's `posterior` in the page while it runs: nothing after its
    submission, round 0's once round 0 has ended and been assembled, round 1's beneath it,
    each unknown's median and intervals as the resource has them; then, succeeded, the
    result's. The rounds are played with fake runs (run-out falling with friction) and
    assembled by the job driver, as tests/service/test_service_calibrations.py does."""
    from selenium.webdriver.common.by import By
    from service_support import tiny_request

    from worker.jobdriver import execute_job

    friction = "scene.contact.tangential.friction"
    driver = browser
    key = open_live_with_key(driver, live, "team-posterior")
    body = {"scene": tiny_request(), "parameters": [{"path": friction, "min": 0.2, "max": 0.8}],
            "measurements": [{"observable": "runout_m", "value": 0.1, "sigma": 0.01}], "budget": {"max_runs": 16}}
    root = live.app.state.settings.resolved_artifacts_dir

    def play_round(client, calibration_id):
        for job in client.get(f"/v1/calibrations/{calibration_id}").json()["jobs"]:
            if job["state"] == "queued":
                runout = 0.15 - 0.1 * job["values"][friction] + 0.001 * (job["seed"] % 3)
                finish_with(live, job["id"], {"runout": {"final_m": runout, "front_final_m": runout + 0.01,
                                                         "time_s": [0.0, 0.1], "length_m": [0.05, runout]},
                                              "profiles": {}, "peaks": {}, "column": {"aspect_ratio": 0.5},
                                              "cost": {"wall_time_s": 1.0}})
        execute_job(live.app.state.store, calibration_id, root, "test-worker", dispatch=lambda job: None)
        return client.get(f"/v1/calibrations/{calibration_id}").json()

    def rows():
        return driver.execute_script(
            "return [...document.querySelectorAll('#cal-rounds-posterior tbody tr')].map((r) => ({round: r.dataset.round,"
            " path: r.dataset.path, estimate: r.querySelector('td.estimate').textContent,"
            " i95: r.querySelector('td.i95').textContent, bar: !!r.querySelector('svg line.i68')}))")

    def expected(posterior):
        return [{"round": str(r["round"]), "path": friction, "bar": True,
                 "estimate": driver.execute_script("return num(arguments[0], 4)", r["parameters"][0]["estimate"]),
                 "i95": driver.execute_script("return `${num(arguments[0], 3)} … ${num(arguments[1], 3)}`",
                                              *r["parameters"][0]["interval_95"])} for r in posterior["rounds"]]

    with live.client(key) as client:
        calibration_id = client.post("/v1/calibrations", json=body).json()["id"]
        driver.execute_script("watchCalibration(arguments[0])", calibration_id)
        wait_until(lambda: "round 0" in text_of(driver, "#cal-rounds"), 15, what="the calibration watched")
        assert rows() == [] and not driver.find_element(By.ID, "cal-by-round").is_displayed()  # no round has ended

        after_0 = play_round(client, calibration_id)
        assert after_0["state"] == "running" and after_0["posterior"]["round"] == 0
        wait_until(lambda: rows() == expected(after_0["posterior"]), 15, what="round 0's posterior shown")
        assert driver.find_element(By.ID, "cal-watch").get_attribute("data-state") == "running"
        assert driver.find_element(By.ID, "cal-by-round").is_displayed()

        after_1 = play_round(client, calibration_id)  # round 1's design points: its posterior beneath round 0's
        assert after_1["state"] == "running" and [r["round"] for r in after_1["posterior"]["rounds"]] == [0, 1]
        wait_until(lambda: rows() == expected(after_1["posterior"]), 15, what="round 1's posterior shown")
        assert after_1["posterior"]["runs"] > after_0["posterior"]["runs"]

        done = play_round(client, calibration_id)  # the confirmation: the result
        assert done["state"] == "succeeded", done["error"]
        result = client.get(f"/v1/calibrations/{calibration_id}/result").json()
        wait_until(lambda: text_of(driver, f"#cal-posterior tr[data-path='{friction}'] td.estimate"), 15,
                   what="the result shown")
        assert done["posterior"]["parameters"] == result["parameters"] and rows() == expected(done["posterior"])
    assert not severe_console_errors(driver)


def calibration_shown(driver) -> dict:
    return json.loads(driver.execute_script("return document.getElementById('cal-body').textContent"))


@pytest.mark.slow
def test_a_joint_calibration_of_the_designed_case_and_a_preset_is_built_submitted_and_its_answer_shown(live, browser):
    """Several experiments from the page: the designed case (and a copy of it taken earlier)
    and a preset, each with its measurements; the unknowns those scenes share; the budget and
    `store_card`. The POST /v1/calibrations body is the spec expected, a refusal is shown by
    field, the submitted calibration is watched; its answer (posterior, what each experiment
    tells, the next measurement, the stored card) is shown as calibration.json has it."""
    from selenium.webdriver.common.by import By

    driver = browser
    key = open_live_with_key(driver, live, "team-joint")
    wait_until(lambda: estimate_of_the_shown_body(driver) == "ok", 20, what="the estimate of the form's defaults")
    type_into(driver, "d-amount", "30")
    type_into(driver, "d-end-time", "0.1")
    driver.find_element(By.CSS_SELECTOR, "#d-advanced summary").click()
    driver.find_element(By.ID, "d-raw").click()  # the linear law: contact.tangential.friction, as the presets have
    choose(driver, "cal-mode", "joint")
    experiment = "#cal-experiments fieldset.experiment:nth-child({}) {}".format
    wait_until(lambda: "kind: cylinder lift" in text_of(driver, experiment(2, ".exp-kind")), 20, what="the preset's scene loaded")
    path = "scene.contact.tangential.friction"
    wait_until(lambda: driver.find_elements(By.CSS_SELECTOR, f"#cal-path-0 option[value='{path}']"), 10,
               what="the unknown both scenes share")
    choose(driver, "cal-path-0", path)
    type_into(driver, driver.find_element(By.CSS_SELECTOR, experiment(2, "input[data-field='measurements[0].value']"))
              .get_attribute("id"), "32")
    type_into(driver, driver.find_element(By.CSS_SELECTOR, experiment(2, "input[data-field='measurements[0].repeats']"))
              .get_attribute("id"), "3")  # the lab's angle is the mean of three lifts

    # a copy of the designed case keeps the case as it was when copied
    driver.find_element(By.ID, "cal-experiment-add").click()
    driver.find_element(By.CSS_SELECTOR, experiment(3, "button.exp-copy")).click()
    copied = calibration_shown(driver)["experiments"][2]["scene"]
    type_into(driver, "d-end-time", "0.12")
    assert calibration_shown(driver)["experiments"][2]["scene"] == copied and copied["run"]["end_time_s"] == 0.1
    driver.find_element(By.CSS_SELECTOR, experiment(3, "button.exp-remove")).click()
    type_into(driver, "d-end-time", "0.1")

    type_into(driver, "cal-max-runs", "10")
    type_into(driver, "cal-confirmation", "2")
    driver.find_element(By.ID, "cal-store").click()
    type_into(driver, "cal-store-name", "joint sand (ui)")
    type_into(driver, "cal-store-labels", "lab=ui")
    with live.client(key) as client:
        heap = client.get("/v1/presets/heap-lift-a1").json()
    for field in ("seeds", "companion_run"):  # the calibration's to choose: left out of each experiment
        heap["run"].pop(field, None)
    case = shown_body(driver)
    expected = {"experiments": [
        {"name": "case", "scene": case, "measurements": [{"observable": "runout_m", "value": 0.08, "sigma": 0.01}]},
        {"name": "heap", "scene": heap, "measurements": [{"observable": "angle_of_repose_deg", "value": 32, "sigma": 1,
                                                           "repeats": 3}]}],
        "parameters": [{"path": path, "min": 0.2, "max": 0.8, "scale": "linear"}], "seeds_per_point": 2,
        "budget": {"max_runs": 10, "confirmation_runs": 2}, "store_card": {"name": "joint sand (ui)", "labels": {"lab": "ui"}}}
    assert "labels" not in case and "seeds" not in case["run"]
    assert calibration_shown(driver) == expected

    # too small a budget for two experiments: refused beside the field
    driver.execute_script(
        "window.sentBodies = []; const f = window.fetch;"
        "window.fetch = (url, options) => { if (options && options.method === 'POST' && String(url) === '/v1/calibrations')"
        " window.sentBodies.push(options.body); return f(url, options); };")
    driver.find_element(By.ID, "cal-submit").click()
    wait_until(lambda: "refused" in text_of(driver, "#cal-message"), 15, what="the refused calibration")
    note = "#calibrate-form .field-error[data-field='budget.max_runs']"
    assert "below the first round" in text_of(driver, note) and "budget.max_runs" in text_of(driver, "#cal-problems")
    assert driver.execute_script("return document.querySelector(arguments[0]).previousElementSibling.id", note) == "cal-max-runs"
    type_into(driver, "cal-max-runs", "30")
    expected["budget"]["max_runs"] = 30
    driver.find_element(By.ID, "cal-submit").click()
    wait_until(lambda: "submitted" in text_of(driver, "#cal-message"), 15, what="the calibration submitted")
    sent = [json.loads(b) for b in driver.execute_script("return window.sentBodies")]
    assert len(sent) == 2 and sent[1] == expected == calibration_shown(driver)
    calibration_id = driver.execute_script("return calibrationId")
    wait_until(lambda: driver.execute_script("return document.getElementById('cal-watch').dataset.state") == "queued", 10,
               what="the calibration watched")
    assert text_of(driver, "#cal-progress").startswith("0 of 16 runs done so far")
    assert "round 0" in text_of(driver, "#cal-rounds")
    with live.client(key) as client:
        stored = client.get(f"/v1/calibrations/{calibration_id}").json()
        assert stored["state"] == "queued" and {j["experiment"] for j in stored["jobs"]} == {0, 1}

    # its answer, as calibration.json has it (nothing runs on this server: the page is given one)
    result = {"parameters": [{"path": path, "scale": "linear", "min": 0.2, "max": 0.8, "estimate": 0.47,
                              "interval_68": [0.42, 0.52], "interval_95": [0.37, 0.58]}],
              "correlation": [], "rounds": 2, "stop_reason": "converged", "runs": [{}] * 24, "warnings": ["a warning"],
              "experiments": [
                  {"name": "case", "kind": "column_collapse", "runs": 12, "failed_runs": 0, "sensitivity": {path: 2.5},
                   "shrink_alone": {path: 0.7}, "measurements": [{"observable": "runout_m", "value": 0.08, "predicted": 0.081,
                                                                  "predicted_sigma": 0.004, "z": -0.2}]},
                  {"name": "heap", "kind": "cylinder_lift", "runs": 12, "failed_runs": 1, "sensitivity": {path: 0.4},
                   "shrink_alone": {path: 0.1}, "measurements": []}],
              "next_measurement": {"widest_parameter": path, "experiment": "case", "kind": "column_collapse",
                                   "options": [{"experiment": "case", "kind": "column_collapse", "shrink": 0.2, "cpu_s_per_run": 2.0,
                                                "shrink_per_cpu_s": 0.1},
                                               {"experiment": "heap", "kind": "cylinder_lift", "shrink": 0.05, "cpu_s_per_run": 9.0,
                                                "shrink_per_cpu_s": 0.005}], "method": "linearised"},
              "material_card": {"id": "9b2f4c1e-0000-4000-8000-000000000000", "name": "joint sand (ui)", "content": {},
                                "provenance": {}}}
    driver.execute_script("calibrationId = arguments[0]; renderCalibrationResult({links: {plots: {}}}, arguments[1])",
                          calibration_id, result)
    assert text_of(driver, f"#cal-posterior tr[data-path='{path}'] td.estimate") == "0.47"
    assert "0.37 … 0.58" in text_of(driver, f"#cal-posterior tr[data-path='{path}']")
    reports = {tr.get_attribute("data-experiment"): tr.text for tr in driver.find_elements(By.CSS_SELECTOR, "#cal-reports tbody tr")}
    assert "2.5 · 70 %" in reports["case"] and "0.4 · 10 %" in reports["heap"] and "1 failed" in reports["heap"]
    assert "Measure next: repeat case" in text_of(driver, "#cal-next") and "friction" in text_of(driver, "#cal-next")
    assert "stored as card joint sand (ui) (9b2f4c1e)" in text_of(driver, "#cal-stored")
    assert not driver.find_element(By.ID, "cal-card").is_displayed()  # stored already: nothing to save
    with live.client(key) as client:
        assert client.delete(f"/v1/calibrations/{calibration_id}").status_code == 202
    assert not severe_console_errors(driver, expected=("/v1/calibrations - Failed to load resource: the server "
                                                       "responded with a status of 422", "/v1/estimates - Failed to "
                                                       "load resource: the server responded with a status of 422"))


def test_the_page_is_used_from_the_keyboard_alone(live, browser):
    """Keyboard-usable (issue 31): every control the page shows has a name a screen reader
    reads, and a person who never touches the mouse tabs to the key field, enters the key,
    tabs to a finished job's row, opens it with Enter, and tabs on to the form's Submit."""
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    from service import auth

    key = auth.issue_key(live.app.state.store, "team-keyboard")
    with live.client(key) as client:
        job = client.post("/v1/simulations", json=tiny_request()).json()
    finish_with(live, job["id"], point_result(live.app.state.store.get_job(job["id"]).request, 0.11))
    driver = browser
    driver.get(f"{live.url}/ui")
    wait_until(lambda: "API key" in text_of(driver, "#message"), 15, what="the page asking for a key")

    def unnamed() -> list[str]:
        return driver.execute_script("""
            const named = (e) => (e.labels && e.labels.length) || e.getAttribute('aria-label') || e.title
              || e.getAttribute('aria-labelledby') || (e.tagName === 'BUTTON' && e.innerText.trim());
            return [...document.querySelectorAll('input, select, textarea, button')]
              .filter((e) => e.type !== 'hidden' && !named(e)).map((e) => e.outerHTML);""")

    assert unnamed() == []  # shown or folded away: the designer's form, the calibration, the library

    def tab_to(predicate_js: str, what: str, limit: int = 400) -> None:
        for _ in range(limit):
            if driver.execute_script(f"const a = document.activeElement; return !!(a && ({predicate_js}));"):
                return
            ActionChains(driver).send_keys(Keys.TAB).perform()
        raise AssertionError(f"Tab never reached {what}")

    tab_to("a.id === 'key'", "the key field")
    ActionChains(driver).send_keys(key, Keys.ENTER).perform()
    assert driver.execute_script("return sessionStorage.getItem('runout.apiKey')") == key
    row = f"#jobs tr[data-id='{job['id']}']"
    wait_until(lambda: driver.find_elements(By.CSS_SELECTOR, row), 20, what="the job's row")
    tab_to(f"a.matches(\"{row}\")", "the job's row")
    ActionChains(driver).send_keys(Keys.ENTER).perform()
    wait_until(lambda: text_of(driver, "#job-id") == job["id"], 15, what="the job opened by Enter")
    assert unnamed() == []  # the rows' and the job view's own controls too
    tab_to("a.id === 'submit'", "the form's Submit")
    assert severe_console_errors(driver) == []
