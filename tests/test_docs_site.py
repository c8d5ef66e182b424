"""The documentation site, built and opened in a real browser: every page loads without a console error or a
missing image, every internal link reaches a page (and its anchor), and the site search finds the glossary.

Needs the docs extra (mkdocs-material, mkdocstrings, selenium) and Chromium with its driver from the system's
packages (Debian: `apt-get install chromium chromium-driver`); skipped with the reason otherwise.
"""

from __future__ import annotations

import functools
import html.parser
import importlib.util
import os
import shutil
import subprocess
import sys
import threading
import urllib.parse
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MISSING = [m for m in ("mkdocs", "material", "mkdocstrings_handlers.python", "selenium")
           if importlib.util.find_spec(m.split(".")[0]) is None]
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")
pytestmark = [
    pytest.mark.skipif(bool(MISSING), reason=f"needs the docs extra (pip install -e '.[docs]'): missing {MISSING}"),
    pytest.mark.skipif(not (CHROMIUM and DRIVER), reason="needs Chromium and chromedriver "
                       "(apt-get install chromium chromium-driver)"),
]
SEARCH_TIMEOUT = 30
"""Seconds for the search index to load and answer (a web worker fetches and indexes search_index.json)."""


class _Anchors(html.parser.HTMLParser):
    """The ids of a page and the internal hrefs it links to."""

    def __init__(self) -> None:
        super().__init__()
        self.ids: set[str] = set()
        self.hrefs: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        values = dict(attrs)
        if values.get("id"):
            self.ids.add(values["id"])
        if tag == "a" and values.get("href"):
            self.hrefs.append(values["href"])


def _parse(page: Path) -> _Anchors:
    parser = _Anchors()
    parser.feed(page.read_text())
    return parser


def _target(site: Path, page: Path, href: str) -> tuple[Path, str] | None:
    """The built file an internal href points to and its fragment, or None for an external link."""
    url = urllib.parse.urlsplit(href)
    if url.scheme or url.netloc or href.startswith(("mailto:", "javascript:")):
        return None
    path = urllib.parse.unquote(url.path)
    target = page if not path else (page.parent / path).resolve()
    if target.is_dir():
        target = target / "index.html"
    if not target.is_relative_to(site.resolve()):
        return target, ""
    return target, urllib.parse.unquote(url.fragment)


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("site")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
           "NO_MKDOCS_2_WARNING": "1"}
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(ROOT / "mkdocs.yml"),
                           "-d", str(out)], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    return out


@pytest.fixture(scope="module")
def server(site: Path):
    handler = functools.partial(_QuietHandler, directory=str(site))
    httpd = ThreadingHTTPServer(("127.0.0.1", 0), handler)  # port 0: a free port the system picks
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{httpd.server_address[1]}/"
    finally:
        httpd.shutdown()
        httpd.server_close()
        thread.join(timeout=10)


class _QuietHandler(SimpleHTTPRequestHandler):
    def log_message(self, format: str, *args: object) -> None:  # the test reports what fails, not every request
        pass


@pytest.fixture(scope="module")
def browser():
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                 "--window-size=1280,900"):
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(DRIVER), options=options)
    try:
        yield driver
    finally:
        driver.quit()


def _pages(site: Path) -> list[Path]:
    return sorted(p for p in site.rglob("index.html") if "assets" not in p.relative_to(site).parts)


def test_every_internal_link_reaches_a_page_and_its_anchor(site):
    pages = _pages(site)
    assert len(pages) >= 25
    dead = []
    for page in pages:
        for href in _parse(page).hrefs:
            target = _target(site, page, href)
            if target is None:
                continue
            path, fragment = target
            if not path.is_file():
                dead.append(f"{page.relative_to(site)}: {href} (no such file)")
            elif fragment and path.suffix == ".html" and fragment not in _parse(path).ids:
                dead.append(f"{page.relative_to(site)}: {href} (no anchor {fragment!r})")
    assert not dead


def test_every_page_loads_without_console_errors_or_missing_images(site, server, browser):
    problems = []
    for page in _pages(site):
        relative = page.parent.relative_to(site).as_posix()
        url = server if relative == "." else f"{server}{relative}/"
        browser.get(url)
        broken = browser.execute_script(
            "return Array.from(document.images).filter(i => !i.complete || i.naturalWidth === 0).map(i => i.src)")
        problems += [f"{url}: missing image {src}" for src in broken]
        problems += [f"{url}: console {entry['message']}" for entry in browser.get_log("browser")
                     if entry["level"] == "SEVERE"]
    assert not problems


def test_the_site_search_finds_the_glossarys_itse_entry(server, browser):
    from selenium.common.exceptions import StaleElementReferenceException
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support import expected_conditions
    from selenium.webdriver.support.ui import WebDriverWait

    browser.get(server)
    box = WebDriverWait(browser, SEARCH_TIMEOUT).until(
        expected_conditions.element_to_be_clickable((By.CSS_SELECTOR, "input.md-search__input")))
    box.click()
    box.send_keys("ITSE")

    def glossary_hits(driver) -> list[str]:
        hrefs = [a.get_attribute("href") for a in driver.find_elements(By.CSS_SELECTOR, ".md-search-result__item a")]
        return [h for h in hrefs if urllib.parse.urlsplit(h).path.endswith("/explanation/glossary/")
                and urllib.parse.urlsplit(h).fragment == "itse"]

    # The results list is rebuilt as the search index answers: a link read mid-rebuild is stale, so read again.
    hits = WebDriverWait(browser, SEARCH_TIMEOUT, ignored_exceptions=(StaleElementReferenceException,)).until(
        glossary_hits)
    assert hits[0].startswith(server)
    assert not [e["message"] for e in browser.get_log("browser") if e["level"] == "SEVERE"]
