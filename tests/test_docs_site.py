"""The documentation site builds strictly and shows what it promises in a real browser.

``mkdocs build --strict`` (broken links, missing pages or API objects fail the build), then the
built site is served on localhost and opened in headless Chromium (Debian's package, driven by
Playwright): every env page must show its animated GIF (loaded, with real pixels, several frames)
and the API pages must list the public functions.
"""

from __future__ import annotations

import functools
import http.server
import os
import shutil
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from ilqg_envs.envs.registry import ENV_SPECS

# One worker runs every test of this module, so the site is built once per run (make test:
# --dist loadgroup), not once per worker.
pytestmark = pytest.mark.xdist_group("docs_site")

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    out = tmp_path_factory.mktemp("site")
    env = dict(
        os.environ,
        NO_MKDOCS_2_WARNING="1",
        DISABLE_MKDOCS_2_WARNING="true",
        PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
    )
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "mkdocs",
            "build",
            "--strict",
            "-f",
            str(ROOT / "mkdocs.yml"),
            "-d",
            str(out),
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=env,
        timeout=600,
    )
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-5000:]
    return out


@pytest.fixture(scope="module")
def server(site):
    handler = functools.partial(_QuietHandler, directory=str(site))
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{httpd.server_address[1]}"
    httpd.shutdown()


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):  # keep pytest's output clean
        pass


@pytest.fixture(scope="module")
def browser():
    playwright = pytest.importorskip("playwright.sync_api")
    assert Path(CHROMIUM).exists(), (
        f"headless Chromium expected at {CHROMIUM} (Debian package 'chromium')"
    )
    with playwright.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
        yield b
        b.close()


def _env_ids():
    return list(ENV_SPECS)


def test_every_env_page_shows_its_gif(site, server, browser):
    from PIL import Image

    page = browser.new_page()
    for env_id in _env_ids():
        name = ENV_SPECS[env_id].name
        page.goto(f"{server}/envs/{name}.html")
        assert env_id in page.title() or env_id in page.inner_text("h1"), env_id
        img = page.locator(f'img[src$="{name}.gif"]')
        assert img.count() == 1, f"{env_id}: no GIF on its page"
        img.scroll_into_view_if_needed()
        page.wait_for_function("img => img.complete", arg=img.element_handle(), timeout=10_000)
        width = img.evaluate("img => img.naturalWidth")
        shown = img.evaluate("img => img.getBoundingClientRect().width")
        assert width > 100 and shown > 100, (
            f"{env_id}: GIF not shown (natural {width}, on page {shown})"
        )
        gif = Image.open(site / "envs" / f"{name}.gif")
        assert gif.n_frames >= 10, f"{env_id}: {gif.n_frames} frames, expected an animated episode"
        # the page lists the info keys read off a real env
        assert "Info keys" in page.inner_text("body")
    page.close()


def test_api_pages_list_the_public_functions(server, browser):
    import ilqg_envs

    page = browser.new_page()
    page.goto(f"{server}/api/ilqg_envs.html")
    public = [
        n
        for n in ilqg_envs.__all__
        if not n.startswith("_")
        and n not in ("errors", "__version__")
        and n not in ilqg_envs.__dict__.get("_LAZY", {})
    ]
    missing = [n for n in public if page.locator(f'[id="ilqg_envs.{n}"]').count() == 0]
    assert not missing, f"API page misses {missing}"
    page.goto(f"{server}/api/index.html")
    links = page.locator("article a[href$='.html']").evaluate_all(
        "els => els.map(e => e.textContent)"
    )
    for mod in ("ilqg_envs.envs.lq_env", "ilqg_envs.wrappers.perturbation", "ilqg_envs.scenarios"):
        assert mod in links, f"API index misses {mod}"
    page.close()


def test_no_page_has_a_broken_image(site, server, browser):
    page = browser.new_page()
    broken = []
    for html in sorted(site.glob("*.html")):
        page.goto(f"{server}/{html.name}")
        for src in page.locator("article img").evaluate_all(
            "els => els.filter(e => e.complete && e.naturalWidth === 0).map(e => e.src)"
        ):
            broken.append(f"{html.name}: {src}")
    page.close()
    assert not broken, broken
