"""Open the built site in headless Chromium: every page's images must load, every
navigation link must lead to a page that exists and the search box must find pages from
file:// (the offline plugin); screenshot the front page and an env page.

Usage: ``python docs/check_site.py SITE_DIR [SCREENSHOT_DIR]`` (``make docs-check``). The
screenshots go to ``site-check/`` (gitignored) unless SCREENSHOT_DIR is given:
``make docs-check UPDATE=1`` gives ``docs/screenshots/``, the committed ones. Exit status 1
with a line per problem when a check fails, 2 when Chromium is missing.

Each page is loaded in an iframe of a small harness page (``--allow-file-access-from-files``
lets the harness read it); after the page's scripts ran, the harness lists the page's images
that did not load (``complete`` and a natural width) and the page's navigation links, and
Chromium's ``--dump-dom`` hands that list back.
"""

from __future__ import annotations

import html
import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from urllib.parse import unquote, urlparse

#: Pages screenshotted (relative to the site), and the window size.
SCREENSHOTS = {"index.html": "front-page.png", "env/maze.html": "env-page-maze.png"}
WINDOW = "1280,1600"
#: Where the screenshots go unless told (outside the committed docs/screenshots/).
DEFAULT_SCREENSHOTS = Path("site-check")
#: A word the search must find from file:// (``?q=`` fills the search box on load).
SEARCH_WORD = "maze"

HARNESS = """<!doctype html><html><body>
<iframe id="page" src="{url}" width="1280" height="1600"></iframe>
<pre id="result">pending</pre>
<script>
const frame = document.getElementById("page");
frame.onload = () => setTimeout(() => {{
  const out = document.getElementById("result");
  try {{
    const doc = frame.contentDocument;
    const images = [...doc.images];
    const broken = images.filter(i => !(i.complete && i.naturalWidth > 0))
                         .map(i => i.getAttribute("src"));
    const links = [...doc.querySelectorAll("nav a[href]")].map(a => a.href);
    out.textContent = JSON.stringify({{images: images.length, broken, links}});
  }} catch (e) {{ out.textContent = "ERROR " + e; }}
}}, 1500);
</script></body></html>"""


def chromium() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        found = shutil.which(name)
        if found:
            return found
    print("chromium is missing: apt-get install -y chromium (make docs-check installs it)")
    sys.exit(2)


def _run(browser: str, *args: str) -> str:
    command = [browser, "--headless", "--no-sandbox", "--disable-gpu", *args]
    done = subprocess.run(command, capture_output=True, text=True, timeout=120, check=False)
    return done.stdout


def inspect_page(browser: str, page: Path, scratch: Path) -> dict:
    """What the harness saw of ``page``: image count, images that did not load, nav links."""
    harness = scratch / "harness.html"
    harness.write_text(HARNESS.format(url=page.resolve().as_uri()))
    dom = _run(
        browser,
        "--allow-file-access-from-files",
        "--virtual-time-budget=10000",
        "--dump-dom",
        harness.as_uri(),
    )
    match = re.search(r'<pre id="result">(.*?)</pre>', dom, re.S)
    text = html.unescape(match.group(1)) if match else "no result (the page did not load)"
    if not text.startswith("{"):
        return {"error": text}
    return json.loads(text)


def search_hits(browser: str, site: Path) -> int:
    """How many results the site's search box lists for ``SEARCH_WORD``, opened from disk."""
    dom = _run(
        browser,
        "--virtual-time-budget=10000",
        "--dump-dom",
        f"{(site / 'index.html').resolve().as_uri()}?q={SEARCH_WORD}",
    )
    return dom.count('class="md-search-result__item"')


def main(site: Path, screenshots: Path = DEFAULT_SCREENSHOTS) -> int:
    browser = chromium()
    pages = sorted(p for p in site.rglob("*.html") if p.name != "404.html")
    if not (site / "index.html").is_file():
        print(f"{site}/index.html is missing: run make docs first")
        return 1
    problems = []
    with tempfile.TemporaryDirectory() as tmp:
        for page in pages:
            seen = inspect_page(browser, page, Path(tmp))
            name = page.relative_to(site).as_posix()
            if "error" in seen:
                problems.append(f"{name}: {seen['error']}")
                continue
            problems += [f"{name}: image {src} did not load" for src in seen["broken"]]
            for link in seen["links"]:
                target = urlparse(link)
                if target.scheme != "file":
                    continue
                path = Path(unquote(target.path))
                if not path.exists():
                    problems.append(f"{name}: navigation link {link} leads nowhere")
            print(f"{name}: {seen['images']} images, {len(seen['links'])} navigation links")
    hits = search_hits(browser, site)
    if hits:
        print(f"search from file:// for {SEARCH_WORD!r}: {hits} results")
    else:
        problems.append(f"search from file:// finds nothing for {SEARCH_WORD!r}")
    screenshots.mkdir(parents=True, exist_ok=True)
    for page, shot in SCREENSHOTS.items():
        out = screenshots / shot
        out.unlink(missing_ok=True)  # a committed screenshot must not pass for a new one
        _run(
            browser,
            f"--screenshot={out.resolve()}",
            f"--window-size={WINDOW}",
            "--hide-scrollbars",
            "--virtual-time-budget=5000",
            (site / page).resolve().as_uri(),
        )
        if not out.is_file():
            problems.append(f"no screenshot of {page}")
        else:
            print(f"wrote {out}")
    for problem in problems:
        print(problem)
    return 1 if problems else 0


if __name__ == "__main__":
    if len(sys.argv) not in (2, 3):
        sys.exit("usage: python docs/check_site.py SITE_DIR [SCREENSHOT_DIR]")
    sys.exit(main(*(Path(arg) for arg in sys.argv[1:])))
