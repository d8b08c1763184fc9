"""The browser suite's fixtures: JupyterLab on 127.0.0.1 serving a copy of the course (never the
committed files: autosave writes outputs), and Debian's chromium driven by Playwright for Python
(``/usr/bin/chromium``; Playwright's own browser download cannot work on these machines).

Without chromium or Playwright the suite is skipped, unless ``COURSE_BROWSER_REQUIRED=1`` (CI sets
it), when it fails. A failed test leaves a screenshot in ``build/browser-failures/``.
"""

from __future__ import annotations

import json
import os
import re
import secrets
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
CHROMIUM = Path(os.environ.get("COURSE_CHROMIUM", "/usr/bin/chromium"))
FAILURES = ROOT / "build" / "browser-failures"
# As root, chromium needs --no-sandbox; /dev/shm is small in containers; the rest keeps it from
# calling home (this machine's closed network refuses those connections, noisily).
CHROMIUM_ARGS = ["--no-sandbox", "--disable-dev-shm-usage", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-quic"]


def _unavailable(why: str):
    if os.environ.get("COURSE_BROWSER_REQUIRED") == "1":
        pytest.fail(f"browser suite required (COURSE_BROWSER_REQUIRED=1) but {why}", pytrace=False)
    pytest.skip(why)


@pytest.fixture(scope="session")
def browser():
    if not CHROMIUM.exists():
        _unavailable(f"no chromium at {CHROMIUM} (apt-get install chromium, or set COURSE_CHROMIUM)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _unavailable("playwright is not installed (pip install -e '.[dev]')")
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        yield b
        b.close()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    setattr(item, f"report_{report.when}", report)


class Console:
    """The page's console errors and uncaught exceptions, less known harmless ones."""

    HARMLESS = (
        re.compile(r"Plugin .* took \d+ ?ms to activate"),   # a warning of a slow machine, not an error
        re.compile(r"Failed to load resource: .*favicon"),
    )

    def __init__(self, page):
        self.errors: list[str] = []
        page.on("console", lambda m: m.type == "error" and self._add(m.text))
        page.on("pageerror", lambda e: self._add(f"uncaught: {e}"))

    def _add(self, text: str) -> None:
        if not any(p.search(text) for p in self.HARMLESS):
            self.errors.append(text)


@pytest.fixture
def page(browser, request):
    """A fresh browser context and page; its console errors in ``page.console``; a screenshot on failure."""
    context = browser.new_context(viewport={"width": 1400, "height": 1000})
    pg = context.new_page()
    pg.console = Console(pg)
    yield pg
    report = getattr(request.node, "report_call", None)
    if report is not None and report.failed:
        FAILURES.mkdir(parents=True, exist_ok=True)
        shot = FAILURES / (re.sub(r"[^\w.-]+", "_", request.node.name) + ".png")
        try:
            pg.screenshot(path=str(shot), full_page=True)
            print(f"screenshot of the failure: {shot}")
        except Exception as exc:  # noqa: BLE001 - the failure itself is what matters
            print(f"no screenshot ({exc})")
    context.close()


@dataclass
class Lab:
    url: str
    token: str
    work: Path  # the copy of notebooks/ and exercises/ that JupyterLab serves
    log: Path


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _settings(folder: Path) -> None:
    """User settings of the test's JupyterLab: no news pop-up (it covers the page), no update check, and
    every cell in the DOM (no windowing), so that the tests see the whole notebook."""
    for plugin, values in {"apputils-extension/notification": {"fetchNews": "false", "checkForUpdates": False},
                           "notebook-extension/tracker": {"windowingMode": "none"}}.items():
        path = folder / "@jupyterlab" / f"{plugin}.jupyterlab-settings"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(values))


@pytest.fixture(scope="session")
def lab(tmp_path_factory):
    """JupyterLab on 127.0.0.1 (a free port, a random token) serving a copy of notebooks/ and exercises/."""
    base = tmp_path_factory.mktemp("lab")
    work = base / "course"
    for folder in ("notebooks", "exercises"):
        shutil.copytree(ROOT / folder, work / folder)
    _settings(base / "settings")
    env = {k: v for k, v in os.environ.items() if k != "MPLBACKEND"}
    env.update(JUPYTER_CONFIG_DIR=str(base / "config"), JUPYTER_RUNTIME_DIR=str(base / "runtime"),
               JUPYTERLAB_SETTINGS_DIR=str(base / "settings"), JUPYTERLAB_WORKSPACES_DIR=str(base / "workspaces"))
    port, token = _free_port(), secrets.token_hex(16)
    cmd = [sys.executable, "-m", "jupyterlab", "--no-browser", "--ServerApp.ip=127.0.0.1", f"--ServerApp.port={port}",
           "--ServerApp.port_retries=0", f"--IdentityProvider.token={token}", f"--ServerApp.root_dir={work}"]
    if os.geteuid() == 0:
        cmd.append("--allow-root")  # without it JupyterLab exits at once as root
    log = base / "jupyterlab.log"
    with open(log, "w") as out:
        proc = subprocess.Popen(cmd, cwd=work, env=env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 120
    while True:
        if proc.poll() is not None:
            pytest.fail(f"JupyterLab exited with {proc.returncode}:\n{log.read_text()[-3000:]}", pytrace=False)
        try:
            with urllib.request.urlopen(f"{url}/api/status?token={token}", timeout=2):
                break
        except OSError:
            if time.monotonic() > deadline:
                proc.kill()
                pytest.fail(f"JupyterLab did not answer within 120 s:\n{log.read_text()[-3000:]}", pytrace=False)
            time.sleep(0.5)
    yield Lab(url, token, work, log)
    proc.terminate()
    try:
        proc.wait(timeout=15)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


class LabPage:
    """A notebook open in JupyterLab, driven as a student would: Run All, move a control, type an answer."""

    # JupyterLab's own DOM: its stable class names (the ones galata's helpers use).
    CELL = ".jp-Notebook .jp-Cell"
    STATUS = ".jp-Notebook-ExecutionIndicator"
    KERNEL_NAME = ".jp-KernelName"

    def __init__(self, page, lab: Lab):
        self.page, self.lab = page, lab
        self.path: Path | None = None

    def open(self, relative: str) -> None:
        """Open a notebook of the copy in a fresh workspace and wait for its kernel."""
        self.path = self.lab.work / relative
        # ?reset: a workspace with this notebook only (not the previous test's tabs).
        self.page.goto(f"{self.lab.url}/lab/tree/{relative}?reset&token={self.lab.token}")
        self.page.locator(self.CELL).first.wait_for(timeout=60_000)
        # Right after opening, the indicator may say idle while the kernel is not yet there ("No Kernel"; Run All
        # would then ask to select one): wait for the kernel's name, then for it to stay idle.
        self.page.wait_for_function(
            f"() => {{ const k = document.querySelector('{self.KERNEL_NAME}'); return k && /Python/.test(k.textContent); }}",
            timeout=90_000)
        self.wait_idle(timeout=90)

    def kernel_status(self) -> str:
        return self.page.evaluate(
            f"() => {{ const s = document.querySelector('{self.STATUS}'); return s ? s.getAttribute('data-status') : ''; }}")

    def running(self) -> bool:
        return self.page.evaluate(
            f"() => [...document.querySelectorAll('{self.CELL} .jp-InputPrompt')].some(p => p.textContent.includes('*'))")

    def wait_idle(self, timeout: float, quiet: float = 3.0) -> None:
        """Until the kernel has been idle, with no cell queued, for ``quiet`` seconds."""
        deadline, since = time.monotonic() + timeout, None
        while time.monotonic() < deadline:
            if self.kernel_status() == "idle" and not self.running():
                since = since or time.monotonic()
                if time.monotonic() - since >= quiet:
                    return
            else:
                since = None
            time.sleep(0.25)
        raise AssertionError(f"the kernel was still busy after {timeout:.0f} s (status {self.kernel_status()!r})")

    def menu(self, menu: str, item: str) -> None:
        """Click a main-menu entry by its label, as a student would (e.g. Run > Run All Cells)."""
        self.page.locator(".lm-MenuBar-item", has_text=menu).first.click()
        label = self.page.locator(".lm-Menu-itemLabel", has_text=re.compile(f"^{re.escape(item)}$"))
        self.page.locator(".lm-Menu-item").filter(has=label).first.click()

    def run_all(self, timeout: float = 300) -> None:
        self.menu("Run", "Run All Cells")
        self.page.wait_for_timeout(1000)
        self.wait_idle(timeout)

    def saved(self):
        """Save, then read the notebook back from disk (the outputs the kernel produced, exactly)."""
        import nbformat

        before = self.path.stat().st_mtime_ns
        self.menu("File", "Save Notebook")
        deadline = time.monotonic() + 30
        while self.path.stat().st_mtime_ns == before:
            if time.monotonic() > deadline:
                raise AssertionError(f"{self.path.name} was not saved within 30 s")
            time.sleep(0.2)
        time.sleep(0.5)
        return nbformat.read(self.path, as_version=4)

    def wait_widgets_rendered(self, timeout: float = 60) -> None:
        """Until no output says "Loading widget…"; then no widget may have failed to display."""
        deadline = time.monotonic() + timeout
        while self.page.get_by_text("Loading widget").count():
            if time.monotonic() > deadline:
                raise AssertionError(f"widgets still loading after {timeout:.0f} s")
            time.sleep(0.25)
        failed = self.page.get_by_text("Error displaying widget").count()
        assert not failed, f"{failed} widget(s) failed to display (model not found?)"

    def image_digest(self, img) -> str:
        """SHA-256 of the image an <img> shows (its bytes, not its blob URL, which changes on every update)."""
        return img.evaluate("""async img => {
            const bytes = await (await fetch(img.src)).arrayBuffer();
            const d = new Uint8Array(await crypto.subtle.digest('SHA-256', bytes));
            return Array.from(d, x => x.toString(16).padStart(2, '0')).join('');
        }""")

    def type_into_cell(self, index: int, text: str) -> None:
        """Replace the source of cell ``index`` by ``text``, typed into its editor."""
        editor = self.page.locator(self.CELL).nth(index).locator(".cm-content")
        editor.click()
        self.page.keyboard.press("Control+a")
        self.page.keyboard.press("Delete")
        # insert_text, not type(): the editor's auto-indent and bracket closing would mangle typed code.
        self.page.keyboard.insert_text(text)
        self.page.keyboard.press("Escape")


def _shut_down_kernels(lab: Lab) -> None:
    """End every session the test opened (their kernels would otherwise idle on until the suite ends)."""
    def call(method: str, path: str):
        req = urllib.request.Request(f"{lab.url}{path}?token={lab.token}", method=method)
        with urllib.request.urlopen(req, timeout=10) as r:
            return json.loads(r.read() or b"null")

    try:
        for session in call("GET", "/api/sessions") or []:
            call("DELETE", f"/api/sessions/{session['id']}")
    except OSError as exc:  # the server is gone: nothing left to shut down
        print(f"could not shut down the kernels: {exc}")


@pytest.fixture
def jlab(page, lab):
    yield LabPage(page, lab)
    _shut_down_kernels(lab)
