"""The documentation as a reader sees it: every page opened in headless Chromium, nothing cut off.

The docs are built with Sphinx into a temporary folder and each page is opened at 1280 x 900
through Selenium. A page fails when it scrolls sideways, when an element of its text column
scrolls or clips its content sideways (a code block too wide for the column), or when an
element sticks out of the element that holds it (a table wider than the text column). The
failure names the page and the element.

It needs the ``docs`` extra (Sphinx, Selenium) and Debian's ``chromium`` and ``chromium-driver``
(``.ci/run`` installs them); without them it is skipped with the reason. The module sources of
``sphinx.ext.viewcode`` (``_modules/``) are code listings as written and are not checked.
"""

from __future__ import annotations

import os
import pathlib
import shutil
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
WINDOW = (1280, 900)
#: Pages Sphinx writes itself (indices, search) and the highlighted module sources.
NOT_CHECKED = {"genindex.html", "search.html", "py-modindex.html"}
#: How many offending elements a page's report lists before it says "and N more".
MAX_LISTED = 5

#: Returns the page's problems: each one names the element (tag, id, classes, the section it is
#: in, the start of its text) and by how many pixels it is too wide. An element is reported
#: only when no element around it was: one code block, not each of its lines.
FIND_OVERFLOWS = r"""
const problems = [];
const root = document.documentElement;
if (root.scrollWidth > root.clientWidth) {
    problems.push(`the page scrolls sideways: ${root.scrollWidth} px of content in a ${root.clientWidth} px window`);
}
const main = document.querySelector('[role="main"]') || document.body;
const reported = [];
function describe(el) {
    let name = el.tagName.toLowerCase();
    if (el.id) name += '#' + el.id;
    for (const cls of el.classList) name += '.' + cls;
    const section = el.closest('section[id], div.section[id]');
    const where = section ? ` in section "${section.id}"` : '';
    const text = (el.innerText || el.getAttribute('src') || '').replace(/\s+/g, ' ').trim().slice(0, 70);
    return `${name}${where} ("${text}")`;
}
for (const el of main.querySelectorAll('*')) {
    if (reported.some((outer) => outer.contains(el))) continue;
    const style = getComputedStyle(el);
    const rect = el.getBoundingClientRect();
    if (style.display === 'none' || style.visibility === 'hidden' || rect.width === 0) continue;
    if (['auto', 'scroll', 'hidden'].includes(style.overflowX) && el.scrollWidth > el.clientWidth + 1) {
        const sizes = `${el.scrollWidth} px in ${el.clientWidth} px`;
        problems.push(`${describe(el)} scrolls or cuts its content sideways: ${sizes}`);
        reported.push(el);
        continue;
    }
    const parent = el.parentElement;
    // An inline box's fragments are measured against the block that lays them out.
    const placed = style.position === 'absolute' || style.position === 'fixed';
    if (parent && getComputedStyle(parent).display !== 'inline' && !placed) {
        // The parent's border box: a box's title may fill its padding (the theme's admonitions do).
        const excess = rect.right - parent.getBoundingClientRect().right;
        if (excess > 1) {
            const container = describe(parent).split(' ')[0];
            problems.push(`${describe(el)} is ${Math.round(excess)} px wider than its container ${container}`);
            reported.push(el);
        }
    }
}
return problems;
"""


def find_browser() -> tuple[str, str]:
    """Chromium's and its driver's paths, or a skip that says what to install."""
    pytest.importorskip("sphinx", reason="Sphinx is missing: pip install -e '.[docs]'")
    pytest.importorskip("selenium", reason="Selenium is missing: pip install -e '.[docs]'")
    browser = next(filter(None, map(shutil.which, ("chromium", "chromium-browser", "google-chrome"))), None)
    driver = shutil.which("chromedriver")
    if browser is None or driver is None:
        pytest.skip("no headless browser: install Debian's chromium and chromium-driver (.ci/run does)")
    return browser, driver


@pytest.fixture(scope="module")
def built_docs(tmp_path_factory) -> pathlib.Path:
    find_browser()
    out = tmp_path_factory.mktemp("docs_html")
    # Offline: the inventories of other projects change links' targets, not the layout.
    env = dict(os.environ, SB3_MADDPG_DOCS_OFFLINE="1")
    command = [sys.executable, "-m", "sphinx", "-q", "-b", "html", str(DOCS), str(out)]
    result = subprocess.run(command, capture_output=True, text=True, timeout=600, env=env, check=False)
    assert result.returncode == 0, result.stderr[-4000:]
    return out


@pytest.fixture(scope="module")
def browser():
    chromium, chromedriver = find_browser()
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = chromium
    for argument in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage"):
        options.add_argument(argument)
    options.add_argument(f"--window-size={WINDOW[0]},{WINDOW[1]}")
    driver = webdriver.Chrome(options=options, service=Service(executable_path=chromedriver))
    # The window's size counts the browser's frame: set the page's viewport itself.
    viewport = {"width": WINDOW[0], "height": WINDOW[1], "deviceScaleFactor": 1, "mobile": False}
    driver.execute_cdp_cmd("Emulation.setDeviceMetricsOverride", viewport)
    driver.set_page_load_timeout(30)
    yield driver
    driver.quit()


def pages(html: pathlib.Path) -> list[pathlib.Path]:
    return sorted(
        path
        for path in html.rglob("*.html")
        if path.name not in NOT_CHECKED and not path.relative_to(html).parts[0].startswith("_")
    )


def page_problems(driver, page: pathlib.Path) -> list[str]:
    driver.get(page.as_uri())
    width = driver.execute_script("return window.innerWidth")
    assert width == WINDOW[0], f"the window is {width} px wide, not {WINDOW[0]}"
    return driver.execute_script(FIND_OVERFLOWS)


def test_every_page_fits_a_1280_px_window(built_docs, browser):
    checked = pages(built_docs)
    sources = [path for path in DOCS.rglob("*.rst") if not path.name.startswith("_") and "_build" not in path.parts]
    assert len(checked) >= len(sources), "a page of docs/ was not built"
    report = []
    for page in checked:
        problems = page_problems(browser, page)
        if problems:
            listed = problems[:MAX_LISTED] + ([f"and {len(problems) - MAX_LISTED} more"] * (len(problems) > MAX_LISTED))
            report.append(f"{page.relative_to(built_docs)}:\n  " + "\n  ".join(listed))
    assert not report, f"{len(report)} of {len(checked)} pages do not fit {WINDOW[0]} px:\n" + "\n".join(report)


FITTING = "<p>Text that wraps at the column's edge, as text does.</p><pre>short = 1</pre>"
TOO_WIDE = {
    "a code block": "<div style='overflow-x: auto'><pre>wide = " + "1 + " * 300 + "1</pre></div>",
    "a table": "<table><tr><td style='white-space: nowrap'>" + "cell " * 300 + "</td></tr></table>",
    "a long name": "<p><code style='white-space: nowrap'>" + "a_long_test_name_" * 40 + "</code></p>",
}


def synthetic_page(tmp_path: pathlib.Path, body: str) -> pathlib.Path:
    page = tmp_path / "page.html"
    page.write_text(f"<html><body><div role='main' style='width: 600px'>{body}</div></body></html>")
    return page


def test_a_page_that_fits_passes(browser, tmp_path):
    assert page_problems(browser, synthetic_page(tmp_path, FITTING)) == []


@pytest.mark.parametrize("what", sorted(TOO_WIDE))
def test_what_does_not_fit_is_found_and_named(browser, tmp_path, what):
    problems = page_problems(browser, synthetic_page(tmp_path, FITTING + TOO_WIDE[what]))
    assert problems, f"{what} wider than the column was not found"
    tag = {"a code block": "div", "a table": "table", "a long name": "code"}[what]
    assert any(problem.startswith(tag) for problem in problems), problems


def test_include_fragments_are_not_built_as_pages(built_docs):
    fragments = [path.relative_to(DOCS) for path in DOCS.rglob("_*.rst")]
    assert fragments, "no fragment found: docs/_speed_envs.rst is one"
    built = [str(path) for path in fragments if (built_docs / path.with_suffix(".html")).exists()]
    assert not built, f"include fragments built as pages of their own: {built} (conf.py's exclude_patterns)"
