"""A real browser for the web page's tests: Debian's chromium, headless, driven by selenium through
the system chromedriver (no browser download: these machines have no outside network).

`.ci/run` installs both packages and sets FLEXSWIM_REQUIRE_BROWSER=1, so in CI a missing browser fails
the tests; elsewhere they are skipped with a one-line reason.
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path
from urllib.parse import urlsplit

import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")
# Screenshots of every page the tests open (artifacts of the run: build/ is not committed).
ARTIFACTS = Path(__file__).resolve().parents[2] / "build" / "test-artifacts" / "web"


def need_browser() -> None:
    """Skip (or, with FLEXSWIM_REQUIRE_BROWSER=1, fail) when chromium or chromedriver is missing."""
    if CHROMIUM and CHROMEDRIVER:
        return
    missing = " and ".join(n for n, p in (("chromium", CHROMIUM), ("chromedriver", CHROMEDRIVER)) if not p)
    reason = f"no {missing} on PATH: apt-get install chromium chromium-driver (as .ci/run does)"
    if os.environ.get("FLEXSWIM_REQUIRE_BROWSER") == "1":
        pytest.fail(f"FLEXSWIM_REQUIRE_BROWSER=1 but {reason}")
    pytest.skip(reason)


def chromium(width: int = 1280, height: int = 1000):
    """A headless chromium (as root it needs --no-sandbox) with the console log kept."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage"):
        options.add_argument(arg)
    options.add_argument(f"--window-size={width},{height}")
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)


def wait_for(predicate, timeout: float = 30.0, poll: float = 0.05, what: str = "condition"):
    """predicate()'s first truthy value within ``timeout`` seconds (exceptions count as falsy)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        try:
            value = predicate()
        except Exception:  # noqa: BLE001 - an element not there yet, a page reloading
            value = None
        if value:
            return value
        time.sleep(poll)
    raise TimeoutError(f"{what}: not within {timeout} s")


def screenshot(driver, name: str, width: int) -> Path:
    """A full-page PNG at ``width`` px under ARTIFACTS (the window is grown to the page's height)."""
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    driver.set_window_size(width, 1000)
    time.sleep(0.3)
    height = driver.execute_script("return document.documentElement.scrollHeight")
    driver.set_window_size(width, min(int(height) + 20, 6000))
    time.sleep(0.3)
    path = ARTIFACTS / f"{name}-{width}.png"
    driver.save_screenshot(str(path))
    return path


def foreign_urls(driver) -> list[str]:
    """Every URL the page loaded or refers to (resources fetched, src/href attributes, style sheets'
    url()s) whose host is not the page's own: the page must come wholly from the service."""
    urls = driver.execute_script(
        """
        const out = performance.getEntriesByType("resource").map((e) => e.name);
        for (const e of document.querySelectorAll("[src], [href]")) {
          out.push(e.getAttribute("src") || e.getAttribute("href"));
        }
        for (const sheet of document.styleSheets) {
          for (const rule of sheet.cssRules) {
            for (const m of rule.cssText.matchAll(/url\\(["']?([^"')]+)/g)) out.push(m[1]);
          }
        }
        return out;
        """
    )
    own = urlsplit(driver.current_url).netloc
    foreign = []
    for url in urls:
        parts = urlsplit(url)
        if parts.scheme in ("blob", "data") or parts.scheme == "" and not url.startswith("//"):
            if parts.scheme == "blob" and urlsplit(parts.path).netloc not in ("", own):
                foreign.append(url)
            continue
        if parts.netloc != own:
            foreign.append(url)
    return foreign


def console_errors(driver) -> list[str]:
    """The browser console's errors since the last call (warnings and debug notes left out)."""
    return [e["message"] for e in driver.get_log("browser") if e["level"] == "SEVERE"]
