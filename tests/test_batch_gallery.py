"""OUTDIR/index.html in a real headless Chromium (Debian's chromium, driven over the DevTools
protocol by tests/cdp.py): one tile per job, every tile's image loads, a failed job shows
its reason and links nowhere, clicking a tile opens its output; and the page is
self-contained (no script, nothing from the network). A screenshot is kept beside the
batch (gallery.png) for a person to look at."""

from __future__ import annotations

import json
import re
import shlex
import shutil
from pathlib import Path
from urllib.parse import unquote, urlparse

import pytest

from tests.batch_helpers import ARM_JOBS, TWIST, report, run_batch, wait_for, write_csv
from tests.conftest import ARM

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
JOBS = {
    **ARM_JOBS,  # a folder of PNG frames, an MP4
    "twist-gif": (TWIST, {"animation": "twist", "frames": "0:8", "output": "twist.gif"}),
    "weights": (ARM, {"command": "weights", "dominant": "true", "output": "weights.png"}),
    "export": (ARM, {"command": "export", "animation": "bend", "frames": "0:3", "output": "bend.npz"}),
    "misspelt": (ARM, {"animation": "dance", "output": "dance.mp4"}),
}
TILES = """JSON.stringify([...document.querySelectorAll('.tile')].map(tile => {
  const image = tile.querySelector('img');
  return {name: tile.querySelector('.name').textContent, href: tile.href || null,
          state: tile.className, command: tile.querySelector('.command').textContent,
          reason: (tile.querySelector('.reason') || {}).textContent || null,
          complete: image.complete, width: image.naturalWidth, src: image.src};
}))"""


def test_the_gallery_is_self_contained(tmp_path):
    """Read as text (no browser needed): no script, no link or source off the disk."""
    job_list = write_csv(tmp_path / "jobs.csv", {"arm-wave": ARM_JOBS["arm-wave"]})
    assert run_batch(job_list, tmp_path / "out", "--workers", 1) == 0
    page = (tmp_path / "out" / "index.html").read_text()
    assert "<script" not in page.lower() and "<link" not in page.lower()
    addresses = re.findall(r'(?:src|href)="([^"]*)"', page)
    assert addresses and not [a for a in addresses if re.match(r"[a-z]+://", a) or a.startswith("//")]


@pytest.fixture(scope="module")
def gallery(tmp_path_factory):
    folder = tmp_path_factory.mktemp("gallery")
    job_list = write_csv(folder / "jobs.csv", JOBS)
    assert run_batch(job_list, folder / "out", "--workers", 2) == 1  # the misspelt clip fails
    return folder / "out"


@pytest.fixture
def browser(tmp_path):
    if CHROMIUM is None:
        pytest.skip("Chromium is not installed: the gallery's browser test needs Debian's "
                    "chromium (apt-get install chromium; .ci/run installs it)")
    from tests.cdp import Browser

    with Browser(CHROMIUM, tmp_path / "profile") as session:
        session.call("Page.enable")
        session.call("Network.enable")
        yield session


def open_page(browser, path: Path) -> None:
    """Load the page, and wait until every image has loaded (the tiles' images load
    lazily: each is scrolled into view in turn; one that fails times the wait out). The
    load event alone is not enough: one of the blank page before it may already be
    waiting, and on the blank page there is no image to wait for. Nor is ``complete``
    alone: Chromium can report it before the picture's size is known (naturalWidth 0)."""
    url = path.as_uri()
    browser.call("Page.navigate", url=url)
    browser.wait_event("Page.loadEventFired")
    wait_for(lambda: browser.evaluate(
        f"location.href === {json.dumps(url)} && document.readyState === 'complete' && "
        "document.images.length === document.querySelectorAll('.tile').length && "
        "document.images.length > 0 && "
        "[...document.images].every(image => image.scrollIntoView() || "
        "(image.complete && image.naturalWidth > 0))"),
        60, "the page and the tiles' images")
    browser.evaluate("window.scrollTo(0, 0)")


def test_every_tile_shows_its_picture_and_links_to_its_output(gallery, browser):
    open_page(browser, gallery / "index.html")
    tiles = json.loads(browser.evaluate(TILES))
    jobs = {job["name"]: job for job in report(gallery)["jobs"]}
    assert [tile["name"] for tile in tiles] == list(JOBS)
    for tile in tiles:
        assert tile["complete"] and tile["width"] > 0, tile  # its image loaded
        job = jobs[tile["name"]]
        words = shlex.split(tile["command"])  # the row as the command line it stands for
        assert tile["command"] == job["command_line"] and words[:2] == ["skincli", job["command"]]
        assert words[-2:] == ["-o", job["output"]] and all(f"--{k}" in words for k in JOBS[job["name"]][1]
                                                          if k not in ("command", "output"))
        if job["state"] == "failed":
            assert tile["href"] is None and tile["reason"] == job["error"]
            assert "dance" in tile["reason"] and tile["reason"].startswith("line ")
            continue
        target = Path(unquote(urlparse(tile["href"]).path))
        assert target.is_file() and target.relative_to(gallery).as_posix() == sorted(job["outputs"])[0]
        if job["command"] != "export":  # a poster of the job's own frames, not a placeholder
            assert tile["src"].startswith((gallery / ".skincli-posters").as_uri()), tile
    requests = [e["params"]["request"]["url"] for e in browser.events
                if e.get("method") == "Network.requestWillBeSent"]
    assert requests and all(url.startswith(("file://", "data:")) for url in requests)
    browser.screenshot(gallery / "gallery.png")
    assert (gallery / "gallery.png").stat().st_size > 10_000


def test_clicking_a_tile_opens_its_output(gallery, browser):
    open_page(browser, gallery / "index.html")
    box = json.loads(browser.evaluate(
        "JSON.stringify([...document.querySelectorAll('a.tile')].map(t => {"
        "const r = t.getBoundingClientRect(); return {href: t.href, x: r.x + r.width / 2,"
        " y: r.y + r.height / 2, name: t.querySelector('.name').textContent}; }))"))
    video = next(tile for tile in box if tile["name"] == "arm-wave")
    for kind in ("mousePressed", "mouseReleased"):
        browser.call("Input.dispatchMouseEvent", type=kind, x=video["x"], y=video["y"],
                     button="left", clickCount=1)
    browser.wait_event("Page.frameNavigated", where=lambda p: p["frame"]["url"] == video["href"])
    opened = Path(unquote(urlparse(video["href"]).path))
    assert opened == gallery / "arm-wave.mp4" and opened.is_file()
