"""The web page in a real browser (headless Debian chromium, through selenium): submit through the form,
watch the progress move, read the result, figures, time series and fits, cancel, API keys, the
service's own error messages beside their fields, and that every page comes wholly from the service.
A screenshot of every page is kept under build/test-artifacts/web."""

from __future__ import annotations

import json

import pytest
from support.browser import (
    chromium,
    console_errors,
    foreign_urls,
    need_browser,
    screenshot,
    wait_for,
)
from support.server import ENDLESS, FAST, _wait, serving

pytestmark = pytest.mark.slow

# A simulation of a few seconds (progress is reported once per simulated period, so the page sees it
# move): 10 elements, T/20, at most 60 periods at a tolerance it does not reach before about 40.
WATCHED = {"panels": 10, "steps_per_period": 20, "max_periods": 60, "tolerance": 1e-4}


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    need_browser()
    with serving(tmp_path_factory.mktemp("web") / "jobs.sqlite3") as (http, _):
        yield http


@pytest.fixture(scope="module")
def browser():
    need_browser()
    driver = chromium()
    yield driver
    driver.quit()


def by(driver, css: str):
    return driver.find_element("css selector", css)


def all_by(driver, css: str):
    return driver.find_elements("css selector", css)


def field(driver, path: str):
    return driver.find_element("id", f"f-{path}")


def set_field(driver, path: str, value: str) -> None:
    """Type ``value`` into the form's field ``path`` (unfolding its section first)."""
    element = field(driver, path)
    section = path.split(".")[0]
    folded = all_by(driver, f"details#more-{section}:not([open]) > summary")
    if folded:
        folded[0].click()
    element.clear()
    element.send_keys(value)


def open_home(driver, base: str) -> None:
    driver.get(base + "/")
    wait_for(lambda: field(driver, "gait.amplitude"), what="the simulation form")


def assert_own_assets(driver) -> None:
    foreign = foreign_urls(driver)
    assert not foreign, f"{driver.current_url} refers to other hosts: {foreign}"


def test_submit_watch_and_read_a_simulation(server, browser):
    base = str(server.base_url)
    open_home(browser, base)
    assert_own_assets(browser)
    for name, value in WATCHED.items():
        set_field(browser, f"numerics.{name}", str(value))
    by(browser, "#simulation-form button[type=submit]").click()
    wait_for(lambda: "/jobs/" in browser.current_url, what="the job page after submitting")
    job_id = browser.current_url.rsplit("/", 1)[1]

    # The progress the page shows, sampled until it says succeeded.
    seen = []

    def done() -> bool:
        text = by(browser, "#job-progress-text").text
        if not seen or seen[-1] != text:
            seen.append(text)
        return by(browser, "#job-status").text == "succeeded" and bool(all_by(browser, "#result-table"))

    wait_for(done, timeout=120, poll=0.02, what="the job to succeed on its page")
    below = [t for t in seen if t.endswith("%") and int(t.split()[0]) < 100]
    assert len(set(below)) >= 2, f"progress shown below 100 %: {seen}"

    job = server.get(f"/v1/jobs/{job_id}").json()
    assert job["status"] == "succeeded" and job["result"]["spec"]["numerics"]["panels"] == WATCHED["panels"]
    st_cell = by(browser, "#result-table tr[data-field=St] td.num")
    # The cell rounds to 5 significant figures and keeps the API's number exactly in data-value.
    assert json.loads(st_cell.get_attribute("data-value")) == job["result"]["St"]
    shown = st_cell.find_element("css selector", ".v").text
    assert float(shown) == pytest.approx(job["result"]["St"], rel=5e-5)
    for name in ("Re", "Sw", "U", "thrust", "drag", "power", "converged", "residual"):
        cell = by(browser, f"#result-table tr[data-field={name}] td.num")
        assert json.loads(cell.get_attribute("data-value")) == job["result"][name], name

    figure = wait_for(
        lambda: browser.execute_script(
            "const i = document.querySelector('img.figure[data-name=transient]');"
            "return i && i.complete && i.naturalWidth;"
        ),
        what="the transient figure to load",
    )
    assert figure > 0
    lines = wait_for(lambda: all_by(browser, "#timeseries-plot svg path"), what="the time-series plot")
    assert len(lines) == 5  # U, V, thrust, drag, lateral force
    links = [a.get_attribute("href") for a in all_by(browser, ".downloads a")]
    assert any(href.endswith(f"/v1/jobs/{job_id}") for href in links)
    assert any("timeseries?format=csv" in href for href in links)
    assert any("timeseries?format=hdf5" in href for href in links)
    assert_own_assets(browser)
    assert not console_errors(browser)
    screenshot(browser, "job", 1280)
    screenshot(browser, "job", 390)

    # The job list on the home page shows it, succeeded.
    open_home(browser, base)
    row = wait_for(lambda: by(browser, f"#job-{job_id}"), what="the job in the list")
    assert row.get_attribute("data-status") == "succeeded"
    assert row.find_element("css selector", "progress").get_attribute("value") == "1"
    screenshot(browser, "home", 1280)
    screenshot(browser, "home", 390)


def test_every_control_is_labelled_and_the_tabs_work_from_the_keyboard(server, browser):
    from selenium.webdriver.common.keys import Keys

    open_home(browser, str(server.base_url))
    unlabelled = browser.execute_script(
        """
        return [...document.querySelectorAll("input, select, button, progress")].filter((e) =>
          !(e.labels && e.labels.length) && !e.getAttribute("aria-label") && !e.textContent.trim()
        ).map((e) => e.outerHTML.slice(0, 80));
        """
    )
    assert not unlabelled
    assert browser.execute_script("return [...document.images].every((i) => i.hasAttribute('alt'))")
    # The kinds of job are tabs: the arrow keys move between them, and the panel follows.
    by(browser, "#tab-simulation").send_keys(Keys.ARROW_RIGHT)
    assert by(browser, "#tab-preset").get_attribute("aria-selected") == "true"
    assert by(browser, "#panel-preset").is_displayed() and not by(browser, "#panel-simulation").is_displayed()
    assert browser.switch_to.active_element == by(browser, "#tab-preset")
    by(browser, "#tab-preset").send_keys(Keys.ARROW_LEFT)
    assert by(browser, "#panel-simulation").is_displayed()
    # Enter in a field submits the form (here refused: the message appears beside the field).
    box = field(browser, "gait.frequency")
    box.clear()
    box.send_keys("0", Keys.ENTER)
    assert wait_for(lambda: by(browser, "[id='e-gait.frequency']").text, what="the frequency's message")


def test_a_bad_value_shows_the_services_message_beside_its_field(server, browser):
    def submit_and_read(values: dict, fields: list[str]) -> dict:
        open_home(browser, str(server.base_url))
        for path, text in values.items():
            set_field(browser, path, text)
        by(browser, "#simulation-form button[type=submit]").click()
        wait_for(lambda: by(browser, f"[id='e-{fields[0]}']").text, what=f"the message at {fields[0]}")
        assert "/jobs/" not in browser.current_url  # nothing was submitted
        for path in fields:
            assert field(browser, path).get_attribute("aria-invalid") == "true", path
        return {path: by(browser, f"[id='e-{path}']").text for path in fields}

    # Two fields out of their ranges: each gets the service's message for it.
    bad = {"gait.amplitude": "abc", "numerics.panels": "3"}
    shown = submit_and_read(bad, list(bad))
    body = {"kind": "simulation", "spec": {"gait": {"amplitude": "abc"}, "numerics": {"panels": 3}}}
    problem = server.post("/v1/jobs", json=body).json()
    assert shown == {e["field"].removeprefix("spec."): e["message"] for e in problem["errors"]}
    screenshot(browser, "form-error", 1280)
    assert_own_assets(browser)
    # A check of the whole spec (the amplitude against the body's length and the spine): its message,
    # which names the amplitude, is shown at the amplitude.
    shown = submit_and_read({"gait.amplitude": "0.9"}, ["gait.amplitude"])
    body = {"kind": "simulation", "spec": {"gait": {"amplitude": 0.9}}}
    problem = server.post("/v1/jobs", json=body).json()
    assert [e["field"] for e in problem["errors"]] == ["spec"]
    assert shown["gait.amplitude"] == problem["errors"][0]["message"]
    assert "allowed range is 0 <= A* <= 0.5" in shown["gait.amplitude"]


def test_a_sweep_from_a_spec_file_shows_its_fit_table(server, browser, tmp_path):
    # Three vortex-drag cases (C_P = 0, alpha = 0) at three amplitudes under the fit's A* < 0.1: p is fitted.
    cases = [{"gait": {"amplitude": a}, "numerics": FAST} for a in (0.04, 0.06, 0.08)]
    spec_file = tmp_path / "sweep.json"
    spec_file.write_text(json.dumps(cases))
    open_home(browser, str(server.base_url))
    by(browser, "#tab-file").click()
    by(browser, "#f-file").send_keys(str(spec_file))
    by(browser, "#file-form button[type=submit]").click()
    wait_for(lambda: "/jobs/" in browser.current_url, what="the sweep's page")
    job_id = browser.current_url.rsplit("/", 1)[1]
    wait_for(lambda: all_by(browser, "#fit-table tr[data-fit=p]"), timeout=120, what="the fit table")
    fit = server.get(f"/v1/jobs/{job_id}").json()["result"]["fit"]
    p_row = by(browser, "#fit-table tr[data-fit=p]")
    value, stderr, n = (td.text for td in p_row.find_elements("css selector", "td"))
    assert float(value) == pytest.approx(fit["p"]["value"], rel=5e-5)
    assert float(stderr) == pytest.approx(fit["p"]["stderr"], rel=5e-5) and int(n) == fit["p"]["n"] == 3
    assert len(all_by(browser, "#cases-table tbody tr")) == 3
    assert_own_assets(browser)
    screenshot(browser, "sweep", 1280)


def test_a_job_submitted_with_animate_shows_its_wake_animation(server, browser):
    open_home(browser, str(server.base_url))
    console_errors(browser)  # the log so far (an earlier test's refusals): from here on, none
    for name, value in FAST.items():
        set_field(browser, f"numerics.{name}", str(value))
    by(browser, "#f-animate").click()
    by(browser, "#simulation-form button[type=submit]").click()
    wait_for(lambda: "/jobs/" in browser.current_url, what="the job page")
    job_id = browser.current_url.rsplit("/", 1)[1]
    width = wait_for(
        lambda: browser.execute_script(
            "const i = document.getElementById('animation'); return i && i.complete && i.naturalWidth;"
        ),
        timeout=120,
        what="the animation to load",
    )
    assert width > 0
    assert server.get(f"/v1/jobs/{job_id}/figures").json()["animation"] == f"/v1/jobs/{job_id}/animation"
    assert not console_errors(browser)
    assert_own_assets(browser)


def test_cancel_from_the_job_page(server, browser):
    job = server.post("/v1/jobs", json={"kind": "simulation", "spec": {"numerics": ENDLESS}}).json()
    browser.get(f"{server.base_url}/jobs/{job['id']}")
    button = wait_for(lambda: by(browser, "#cancel-job"), what="the cancel button")
    wait_for(lambda: server.get(f"/v1/jobs/{job['id']}").json()["status"] == "running", what="running")
    button.click()
    wait_for(lambda: by(browser, "#job-status").text == "cancelled", what="cancelled on the page")
    assert _wait(server, job["id"])["status"] == "cancelled"
    assert not all_by(browser, "#cancel-job")
    assert_own_assets(browser)


def test_an_unknown_job_says_so(server, browser):
    browser.get(f"{server.base_url}/jobs/no-such-job")
    text = wait_for(lambda: by(browser, "#job-missing").text, what="the missing job's message")
    assert "no job" in text
    assert_own_assets(browser)


def test_with_api_keys_a_wrong_key_sees_nothing(tmp_path):
    need_browser()
    env = {"FLEXSWIM_API_KEYS": "key-one,key-two"}
    with serving(tmp_path / "jobs.sqlite3", env=env) as (http, _):
        mine = {"numerics": FAST, "drag": {"cp": 0.01}}
        job = http.post(
            "/v1/jobs", json={"kind": "simulation", "spec": mine}, headers={"X-API-Key": "key-one"}
        ).json()
        base = str(http.base_url)
        driver = chromium()
        try:
            # No key yet: the page asks for one, and shows no job.
            open_home(driver, base)
            status = wait_for(lambda: by(driver, "#key-status").text, what="the key prompt")
            assert "needs an API key" in status and by(driver, "#keybar").is_displayed()
            assert not all_by(driver, "table.jobs tbody tr")
            for key, sees in (("not-a-key", False), ("key-two", False), ("key-one", True)):
                box = by(driver, "#api-key")
                box.clear()
                box.send_keys(key)
                by(driver, "#keybar button[type=submit]").click()
                wait_for(lambda: field(driver, "gait.amplitude"), what="the page after the key")
                message = wait_for(
                    lambda: all_by(driver, "table.jobs tbody tr") or "No job" in by(driver, "#main").text,
                    what="the job list",
                )
                assert bool(all_by(driver, f"#job-{job['id']}")) == sees, key
                if key == "not-a-key":
                    assert "refused this key" in by(driver, "#key-status").text
                    assert "needs a valid API key" in by(driver, "#main").text
                driver.get(f"{base}/jobs/{job['id']}")
                wait_for(lambda: all_by(driver, "#job-status, #job-missing"), what="the job page")
                assert bool(all_by(driver, "#job-status")) == sees, key
                assert message
                assert_own_assets(driver)
                screenshot(driver, f"keys-{key}", 1280)
                driver.get(base + "/")
        finally:
            driver.quit()


def test_the_page_and_its_assets_are_served_here(server):
    page = server.get("/")
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    assert server.get("/jobs/anything").text == page.text
    for name, kind in (("app.js", "text/javascript"), ("app.css", "text/css"), ("icon.svg", "image/svg+xml")):
        r = server.get(f"/web/{name}")
        assert r.status_code == 200 and r.headers["content-type"].startswith(kind)
        # No other host named (the SVG namespace is a name, not an address: nothing is fetched from it).
        text = r.text.replace("http://www.w3.org/2000/svg", "")
        assert "http://" not in text and "https://" not in text and "//" + "cdn" not in text, name
    missing = server.get("/web/../settings.py")
    assert missing.status_code == 404
    assert server.get("/web/nothing.js").json()["detail"].startswith("no web asset 'nothing.js'")
