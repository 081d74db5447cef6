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
