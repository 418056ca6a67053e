"""report.html opens in a real (headless) browser with every figure and the animation loaded.

How: the report has no JavaScript, and nothing is injected into it. A
test-only page (``check.html``) shows each report under test in an iframe;
when that page's ``load`` event fires, every image of every iframe has
finished loading or failed (a document's load waits for its images and its
subframes), and a small script writes, for each ``<img>``, ``complete`` and
``naturalWidth`` x ``naturalHeight`` into the page as JSON, with the URLs of
any resource the report fetched. Chromium runs headless with ``--dump-dom``,
which prints the DOM after the page has loaded and the virtual time budget has
run out; the test reads the JSON back. An image that the browser could not
decode has ``naturalWidth == 0``, so a broken figure fails the check, and the
check is itself tested on copies of the report with a corrupted GIF and with
an image pointing at a neighbouring file (which a mailed report would lack).

Only the reports are copied into the temporary folder, so anything a report
would need beside it is missing there. The page reads its iframes' documents,
which file:// pages may do only with ``--allow-file-access-from-files``; a
fresh ``--user-data-dir`` keeps the run independent of any profile. Chromium
runs in its own process group, killed when the check ends or times out.
"""

from __future__ import annotations

import html
import json
import os
import re
import shutil
import signal
import subprocess
from pathlib import Path

import pytest
from PIL import Image
from test_report import FIGURES, parse, write_toy_scenario

from musv.cli import main

#: Names the Chromium binary goes by (Debian: ``chromium``).
BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
#: Seconds before the browser is killed.
TIMEOUT_S = 60

CHECK_PAGE = """<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>image check</title></head><body>
{frames}
<pre id="result">pending</pre>
<script>
window.addEventListener("load", () => {{
  const out = document.getElementById("result");
  try {{
    const result = {{}};
    for (const frame of document.querySelectorAll("iframe")) {{
      const doc = frame.contentDocument;
      result[frame.dataset.name] = {{
        title: doc.title,
        images: Array.from(doc.images).map((img) => ({{
          alt: img.alt, complete: img.complete,
          width: img.naturalWidth, height: img.naturalHeight,
        }})),
        fetched: frame.contentWindow.performance.getEntriesByType("resource").map((e) => e.name),
      }};
    }}
    out.textContent = "RESULT " + JSON.stringify(result);
  }} catch (err) {{
    out.textContent = "ERROR " + err;
  }}
}});
</script>
</body></html>
"""


def find_browser() -> str | None:
    """Path of a Chromium-family browser, or None."""
    for name in BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    return "/usr/bin/chromium" if os.access("/usr/bin/chromium", os.X_OK) else None


def dump_dom(browser: str, url: str, profile: Path) -> str:
    """The DOM of ``url`` after load, from headless Chromium; the browser is always killed."""
    cmd = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
           "--disable-quic", "--no-first-run", "--no-default-browser-check",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           "--disable-extensions", "--allow-file-access-from-files",
           f"--user-data-dir={profile}", "--virtual-time-budget=5000", "--dump-dom", url]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)  # its own group: its helpers die with it
    try:
        out, err = proc.communicate(timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{browser} did not finish within {TIMEOUT_S} s")
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait()
    if proc.returncode != 0:
        pytest.fail(f"{browser} exited with {proc.returncode}: {err[-2000:]}")
    return out


def check_in_browser(browser: str, pages: dict[str, Path], workdir: Path) -> dict[str, dict]:
    """Open each page in an iframe of a check page; name -> its title, images and fetches."""
    site = workdir / "site"
    site.mkdir()
    frames = []
    for name, page in pages.items():
        shutil.copy(page, site / f"{name}.html")
        frames.append(f'<iframe data-name="{name}" src="{name}.html" '
                      'style="width:1200px;height:900px"></iframe>')
    (site / "check.html").write_text(CHECK_PAGE.format(frames="\n".join(frames)), encoding="utf-8")
    dom = dump_dom(browser, (site / "check.html").as_uri(), workdir / "profile")
    found = re.search(r'<pre id="result">(.*?)</pre>', dom, re.S)
    assert found, f"no result in the browser's DOM: {dom[:500]}"
    text = html.unescape(found.group(1))
    assert text.startswith("RESULT "), f"the check page did not run to the end: {text[:500]}"
    return json.loads(text[len("RESULT "):])


def broken(images: list[dict]) -> list[str]:
    """Alt texts of the images the browser did not load."""
    return [i["alt"] for i in images if not (i["complete"] and i["width"] > 0 and i["height"] > 0)]


@pytest.fixture(scope="module")
def browser_results(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, dict], Path]:
    browser = find_browser()
    if browser is None:
        pytest.skip("no Chromium binary (chromium, chromium-browser, google-chrome) on PATH; "
                    "install the Debian package 'chromium' to run the browser test")
    folder = tmp_path_factory.mktemp("browser")
    out = folder / "run"
    assert main(["run", str(write_toy_scenario(folder)), "--out", str(out)]) == 0
    report = out / "report.html"
    text = report.read_text(encoding="utf-8")
    # A corrupted animation: a GIF header cut short, which no browser can decode.
    gif = re.sub(r"data:image/gif;base64,[A-Za-z0-9+/=]+", "data:image/gif;base64,R0lGODlhAAAA",
                 text, count=1)
    # A figure that points at a file beside the report, as a careless report would.
    outside = re.sub(r"data:image/png;base64,[A-Za-z0-9+/=]+", "paths.png", text, count=1)
    assert gif != text and outside != text
    (folder / "broken-gif.html").write_text(gif, encoding="utf-8")
    (folder / "outside.html").write_text(outside, encoding="utf-8")
    pages = {"report": report, "broken_gif": folder / "broken-gif.html",
             "outside": folder / "outside.html"}
    return check_in_browser(browser, pages, folder), out


def test_report_loads_every_figure_and_the_animation(browser_results):
    results, out = browser_results
    report = results["report"]
    assert report["title"].startswith('toy <b>&amp;</b> "run"')  # escaped text reads back as text
    assert len(report["images"]) == len(parse(out / "report.html").srcs) == len(FIGURES) + 1
    assert broken(report["images"]) == []
    assert report["fetched"] == []  # self-contained: the browser fetched nothing
    animation = next(i for i in report["images"] if i["alt"] == "Animation of the run")
    with Image.open(out / "animation.gif") as gif:
        assert (animation["width"], animation["height"]) == gif.size


def test_the_check_catches_a_broken_image(browser_results):
    results, _ = browser_results
    assert broken(results["broken_gif"]["images"]) == ["Animation of the run"]
    outside = results["outside"]["images"]
    assert broken(outside) == [outside[0]["alt"]]  # the first figure, now a missing file
    assert len(broken(results["report"]["images"])) == 0
