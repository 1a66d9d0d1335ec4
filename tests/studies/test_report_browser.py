"""index.html in a real browser: Debian's headless Chromium, driven by selenium through
chromedriver, opens the quick report's page from disk and the test checks that it rendered with no
console error, that the summary table has a row per controller, and that every figure is there
(each plotly figure drawn as SVG, each PNG decoded).

Skipped, saying why, where Chromium or chromedriver is absent; under CI (``CI`` set, as .ci/run runs,
which installs both) their absence is a failure instead, so the test cannot silently stop running."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import pytest

import tensionctl as tc

webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed (pip install '.[test]')")

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")
OPP = Path(__file__).resolve().parents[2] / "designs" / "opp-film-4roll.yaml"

MISSING = "no Chromium/chromedriver on PATH (apt-get install chromium chromium-driver)"

# the machine's network is closed: no background connections (they would hang or log errors)
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--window-size=1400,1000")


@pytest.fixture(scope="module")
def browser():
    if CHROMIUM is None or DRIVER is None:
        if os.environ.get("CI"):
            pytest.fail(f"{MISSING}: .ci/run installs them")
        pytest.skip(MISSING)
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    profile = tempfile.mkdtemp(prefix="tensionctl-chromium-")
    opts = Options()
    opts.binary_location = CHROMIUM
    for flag in FLAGS:
        opts.add_argument(flag)
    opts.add_argument(f"--user-data-dir={profile}")
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(executable_path=DRIVER), options=opts)
    driver.set_page_load_timeout(60)
    try:
        yield driver
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)


def test_report_page_renders_in_chromium(quick_report, browser) -> None:
    browser.get((quick_report / "index.html").resolve().as_uri())
    ready = browser.execute_script("return document.readyState")
    assert ready == "complete"
    assert browser.execute_script("return typeof window.Plotly") == "object"  # plotly.min.js loaded from the folder
    errors = [e for e in browser.get_log("browser") if e["level"] in ("SEVERE", "ERROR")]
    assert not errors, errors
    names = [s.name for s in tc.load_design(OPP).controllers]
    rows = browser.execute_script(
        "return Array.from(document.querySelectorAll('#summary-table tr')).slice(1).map(r => r.cells[0].textContent)")
    assert rows == names
    assert browser.execute_script("return document.querySelector('#summary-table').getBoundingClientRect().height") > 50
    for fig in ("bode", "nyquist", "gang", "step"):
        drawn = browser.execute_script(
            f"const d = document.getElementById('plot-{fig}');"
            "return d && d.querySelectorAll('svg.main-svg').length > 0 && d.querySelectorAll('path.js-line').length > 0"
            " ? d.getBoundingClientRect().height : 0")
        assert drawn > 200, f"plotly figure {fig} not drawn"
    for png in ("envelope", "kappa", "sweep"):
        ok = browser.execute_script(
            f"const i = document.querySelector('#fig-{png} img'); return i && i.complete && i.naturalWidth > 0")
        assert ok, f"{png}.png not shown"
