"""Every HTML report of the command line opened in a real browser (Debian's chromium, headless, through
selenium and chromedriver): no console error, every image decoded, a screenshot taken. Skipped where
chromium, chromedriver or selenium is missing (.ci/run installs them).

With LP_DOCS_SCREENSHOTS=DIR the screenshots are also written to DIR (docs/img/ has the one of
``lp adjust``'s report: LP_DOCS_SCREENSHOTS=docs/img .venv/bin/python -m pytest tests/test_html_browser.py).
"""
from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from tests.helpers import run_lp

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")

webdriver = pytest.importorskip("selenium.webdriver")
if CHROMIUM is None or DRIVER is None:
    pytest.skip("chromium and chromedriver are not installed (apt-get install chromium chromium-driver)",
                allow_module_level=True)

#: the HTML reports: (name, lp arguments without --html)
REPORTS = {
    "adjust": ["adjust", ROOT / "fixtures" / "default.toml", "-q"],
    "montecarlo": ["montecarlo", ROOT / "fixtures" / "default.toml", "--trials", "4", "-q"],
    "calibrate-compare": ["calibrate", "compare", ROOT / "fixtures" / "calibration" / "table1.toml", "--json",
                          "{tmp}/c.json"],
    "vss-reconstruct": ["vss", "reconstruct", "--model", ROOT / "fixtures" / "vss" / "model.opc", "--type", "t-stiffener",
                        "--camera", ROOT / "fixtures" / "vss" / "examples" / "t-stiffener_camera.yaml", "--segments",
                        ROOT / "fixtures" / "vss" / "examples" / "t-stiffener_segments.csv", "--adjust", "--json",
                        "{tmp}/v.json"],
}


#: reports that have fewer figures than one (calibrate compare is a table)
MIN_IMAGES = {"calibrate-compare": 0}


@pytest.fixture(scope="module")
def browser():
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    opts = Options()
    opts.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1280,2000",
              "--allow-file-access-from-files"):
        opts.add_argument(a)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    drv = webdriver.Chrome(service=Service(DRIVER), options=opts)
    yield drv
    drv.quit()


@pytest.mark.parametrize("name", list(REPORTS))
def test_report_opens_cleanly(name, browser, tmp_path, capsys):
    page = tmp_path / f"{name}.html"
    argv = [str(a).replace("{tmp}", str(tmp_path)) for a in REPORTS[name]]
    code, out, err = run_lp(capsys, *argv, "--html", page)
    assert code in (0, 3), err
    assert page.stat().st_size > 1000
    browser.get(page.as_uri())
    state = browser.execute_script("""
        const imgs = Array.from(document.images);
        return {n: imgs.length, broken: imgs.filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.alt || i.src.slice(0, 40)),
                title: document.title, text: document.body.innerText.length};
    """)
    assert state["broken"] == [], f"broken images in {name}: {state['broken']}"
    assert state["n"] >= MIN_IMAGES.get(name, 1) and state["text"] > 100 and state["title"]
    severe = [e for e in browser.get_log("browser") if e["level"] in ("SEVERE", "WARNING")]
    assert severe == [], severe
    shot = tmp_path / f"{name}.png"
    assert browser.save_screenshot(str(shot)) and shot.stat().st_size > 10000
    docs = os.environ.get("LP_DOCS_SCREENSHOTS")
    if docs:
        shutil.copy(shot, Path(docs) / f"html-report-{name}.png")
