"""The documentation site, built and opened in a real browser at 1280x800: every page loads without a console
error or a missing image, no code block is wider than its column, no word of a table cell is broken, the CLI
reference has no empty cell, every internal link reaches a page (and its anchor), nav labels are the pages'
titles, the header shows the version, and the site search ranks the glossary's ITSE first.

The site is built into `site/` at the repository's root (DOCS_SITE_DIR overrides it), with screenshots of the
landing page, each tutorial and the API page under `site/screenshots/` for a reader to look at.

Needs the docs extra (mkdocs-material, mkdocstrings, selenium) and Chromium with its driver from the system's
packages (Debian: `apt-get install chromium chromium-driver`); skipped with the reason otherwise.
"""

from __future__ import annotations

import base64
import functools
import html
import html.parser
import importlib.util
import os
import re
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
WINDOW = (1280, 800)
"""The browser's window, px: a laptop's."""
SCREENSHOTS = ("", "tutorials/score-gain-sets/", "tutorials/tune-a-pid/", "tutorials/own-path-and-payload/",
               "tutorials/train-a-policy/", "tutorials/reproduce-the-paper/", "reference/python-api/")
"""Pages photographed whole, for a reader's review (relative to the site's root)."""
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
def site() -> Path:
    out = Path(os.environ.get("DOCS_SITE_DIR", ROOT / "site"))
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
                 f"--window-size={WINDOW[0]},{WINDOW[1]}"):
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


PAGE_PROBLEMS = """
const problems = [];
for (const img of document.images) {
  if (!img.complete || img.naturalWidth === 0) problems.push(`missing image ${img.src}`);
}
for (const code of document.querySelectorAll("article pre > code")) {
  if (code.scrollWidth > code.clientWidth + 1) {
    problems.push(`code block ${code.scrollWidth} px wide in a ${code.clientWidth} px column: `
                  + code.textContent.trim().split("\\n")[0].slice(0, 80));
  }
}
for (const cell of document.querySelectorAll("article td, article th")) {
  for (const code of cell.querySelectorAll("code")) {
    const lines = new Set(Array.from(code.getClientRects()).filter(r => r.width > 0).map(r => Math.round(r.top)));
    if (lines.size > 1) problems.push(`code broken across lines in a table cell: ${code.textContent}`);
  }
  const walker = document.createTreeWalker(cell, NodeFilter.SHOW_TEXT);
  for (let node = walker.nextNode(); node; node = walker.nextNode()) {
    if (node.parentElement.closest("code")) continue;
    for (const word of node.data.matchAll(/[^\\s-]+/g)) {
      const range = document.createRange();
      range.setStart(node, word.index);
      range.setEnd(node, word.index + word[0].length);
      const lines = new Set(Array.from(range.getClientRects()).filter(r => r.width > 0).map(r => Math.round(r.top)));
      if (lines.size > 1) problems.push(`word broken in a table cell: ${word[0]}`);
    }
  }
}
return problems;
"""
"""JavaScript: what is wrong with the page as the browser laid it out."""


def _url(server: str, site: Path, page: Path) -> str:
    relative = page.parent.relative_to(site).as_posix()
    return server if relative == "." else f"{server}{relative}/"


def test_every_page_renders_at_1280_without_overflow_broken_words_console_errors_or_missing_images(
        site, server, browser):
    problems = []
    for page in _pages(site):
        url = _url(server, site, page)
        browser.get(url)
        problems += [f"{url}: {problem}" for problem in browser.execute_script(PAGE_PROBLEMS)]
        problems += [f"{url}: console {entry['message']}" for entry in browser.get_log("browser")
                     if entry["level"] == "SEVERE"]
    assert not problems


def test_the_page_checks_see_an_overflowing_block_and_a_broken_word(site, server, browser):
    browser.get(server)
    browser.execute_script("""
        const article = document.querySelector("article");
        article.insertAdjacentHTML("beforeend",
          '<pre><code style="white-space: pre">' + "x".repeat(400) + '</code></pre>'
          + '<table><tr><td style="width: 3em; word-break: break-all">convergence.png</td>'
          + '<td style="width: 3em"><code style="white-space: normal">--a-very --long --overwrite</code></td>'
          + '</tr></table>');
    """)
    problems = browser.execute_script(PAGE_PROBLEMS)
    assert any(p.startswith("code block") for p in problems)
    assert any(p.startswith("word broken") for p in problems)
    assert any(p.startswith("code broken") for p in problems)


def test_the_cli_reference_has_no_empty_cell(site, server, browser):
    browser.get(f"{server}reference/cli/")
    rows = browser.execute_script(
        'return Array.from(document.querySelectorAll("article table tbody tr"))'
        '.map(row => Array.from(row.querySelectorAll("td")).map(cell => cell.textContent.trim()))')
    assert len(rows) > 50
    empty = [(cells[0], column) for cells in rows for column, text in enumerate(cells) if not text]
    assert not empty


def test_screenshots_of_the_landing_page_the_tutorials_and_the_api(site, server, browser):
    """Whole pages at the window's width, for a reader to look at (CI keeps site/screenshots/)."""
    folder = site / "screenshots"
    folder.mkdir(exist_ok=True)
    for relative in SCREENSHOTS:
        browser.get(server + relative)
        height = min(browser.execute_script("return document.documentElement.scrollHeight"), 12000)
        shot = browser.execute_cdp_cmd("Page.captureScreenshot", {
            "format": "png", "captureBeyondViewport": True,
            "clip": {"x": 0, "y": 0, "width": WINDOW[0], "height": height, "scale": 1}})
        name = (relative.strip("/").replace("/", "-") or "index") + ".png"
        (folder / name).write_bytes(base64.b64decode(shot["data"]))
        assert (folder / name).stat().st_size > 10_000, name


def test_the_header_shows_the_version(site, server, browser):
    from selenium.webdriver.common.by import By

    import puma_env

    browser.get(server)
    assert puma_env.__version__ in browser.find_element(By.CSS_SELECTOR, ".md-header__topic").text


def test_nav_labels_are_the_pages_titles(site):
    """The navigation names a page by its title (the results' reports and the landing page aside: their titles
    come from their generators and the site's name)."""
    differ = []
    for page in _pages(site):
        text = page.read_text()
        relative = page.parent.relative_to(site).as_posix()
        title = re.search(r"<h1[^>]*>(.*?)</h1>", text, re.S)
        active = re.search(r'md-nav__link--active[^>]*>.*?<span class="md-ellipsis">\s*(.*?)\s*</span>', text, re.S)
        if relative in (".", "screenshots") or relative.startswith("results/") or not (title and active):
            continue
        heading = html.unescape(re.sub(r"<[^>]+>", "", title.group(1))).replace("¶", "").strip()
        if heading != html.unescape(active.group(1)).strip():
            differ.append(f"{relative}: nav {active.group(1).strip()!r}, title {heading!r}")
    assert not differ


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
    first = browser.find_element(By.CSS_SELECTOR, ".md-search-result__item a").get_attribute("href")
    assert urllib.parse.urlsplit(first).path.endswith("/explanation/glossary/"), f"ranked first: {first}"
    assert not [e["message"] for e in browser.get_log("browser") if e["level"] == "SEVERE"]
