"""The live view in a real browser: headless Chromium (Playwright) on `teleop-drake live`.

The live view runs in a child process (the CLI's ``main``, as a user starts
it, in a fork of the test process); the browser loads its Meshcat URL, checks
that the scene holds the named objects, drags two sliders with the mouse and
reads, from the process's status lines, the values the simulation read back
from its Context.
Skipped where Chromium or Playwright is missing (``.ci/run`` installs both).
"""

import os
import queue
import re
import shutil
import signal
import socket
import sys
import threading
import time

import pytest

from teleop_drake.cli import main
from teleop_drake.live import run_live  # noqa: F401 -- loaded before the fork
from teleop_drake.systems.visualization import SCENE_PATHS

CHROMIUM = next(
    (
        p
        for p in (
            os.environ.get("CHROMIUM"),
            shutil.which("chromium"),
            shutil.which("chromium-browser"),
        )
        if p
    ),
    None,
)
pytestmark = pytest.mark.skipif(
    CHROMIUM is None,
    reason=(
        "no Chromium browser installed (Debian: apt-get install chromium; or set CHROMIUM)"
    ),
)
# s: package import + diagram + scene until the URL is printed; measured 12–16 s on a
# 2-core machine at load average 14 (the import is most of it), hence a wide margin
STARTUP_S = 60.0


def _free_port():
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


class _LiveProcess:
    """``teleop-drake live`` (the CLI's ``main``) in a forked child; its stdout lines in a queue.

    A fork of this process, which has imported the package already, skips the
    import a fresh interpreter pays (most of the start-up).
    """

    def __init__(self, scenario, port):
        read_fd, write_fd = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child: the CLI with its stdout into the pipe
            code = 1
            try:
                os.close(read_fd)
                os.dup2(write_fd, 1)
                os.dup2(write_fd, 2)
                sys.stdout = os.fdopen(1, "w", buffering=1)
                code = main(["live", scenario, "--port", str(port), "--duration", "60"])
            finally:
                os._exit(code)
        os.close(write_fd)
        self.pid = pid
        self.stdout = os.fdopen(read_fd, "r")
        self.lines = queue.Queue()
        self.seen = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.stdout:
            self.lines.put(line.rstrip("\n"))

    def wait_for(self, pattern, timeout):
        """The first match of ``pattern`` in a new line, within ``timeout`` s."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                line = self.lines.get(timeout=max(0.01, end - time.monotonic()))
            except queue.Empty:
                break
            self.seen.append(line)
            match = re.search(pattern, line)
            if match:
                return match
        raise AssertionError(
            f"no line matching {pattern!r} in {timeout} s; output:\n"
            + "\n".join(self.seen)
        )

    def stop(self):
        """Ctrl-C (SIGINT) the child, as a user ends the live view; kill it after 10 s."""
        os.kill(self.pid, signal.SIGINT)
        end = time.monotonic() + 10
        while os.waitpid(self.pid, os.WNOHANG) == (0, 0):
            if time.monotonic() > end:
                os.kill(self.pid, signal.SIGKILL)
                os.waitpid(self.pid, 0)
                break
            time.sleep(0.05)
        self._reader.join(timeout=10)
        self.stdout.close()


def _in_effect(line):
    return {
        k: float(v)
        for k, v in re.findall(r"(\w+)=([-+0-9.eE]+)", line.split("in effect:")[1])
    }


def _drag(page, label, fraction):
    """Click the slider ``label`` at ``fraction`` of its width; returns the browser's value."""
    box = page.evaluate(
        """label => {
        const row = [...document.querySelectorAll('li.cr.has-slider')].find(
            li => li.innerText.includes(label));
        row.scrollIntoView({block: 'center'});
        const r = row.querySelector('.slider').getBoundingClientRect();
        return {x: r.x, y: r.y, width: r.width, height: r.height}; }""",
        label,
    )
    page.mouse.click(box["x"] + fraction * box["width"], box["y"] + box["height"] / 2)
    return float(
        page.evaluate(
            """label => [...document.querySelectorAll('li.cr.has-slider')]
        .find(li => li.innerText.includes(label)).querySelector('input').value""",
            label,
        )
    )


def test_live_view_scene_and_sliders_in_chromium():
    sync_api = pytest.importorskip(
        "playwright.sync_api",
        reason=(
            "Playwright missing (pip install playwright; the system Chromium is used, no "
            "browser download)"
        ),
    )
    port = _free_port()
    live = _LiveProcess("kelvin_voigt_wall", port)
    try:
        with sync_api.sync_playwright() as p:
            # the browser starts while the live view imports pydrake
            browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
            page = browser.new_page(viewport={"width": 640, "height": 480})
            url = live.wait_for(r"live view at (http://\S+)", STARTUP_S).group(1)
            assert url.endswith(f":{port}")
            page.goto(url, wait_until="commit")
            # every named object has arrived in the browser's scene tree
            paths = [path.strip("/").split("/") for path in SCENE_PATHS]
            page.wait_for_function(
                """paths => typeof viewer !== 'undefined' && paths.every(p => {
                       const node = viewer.scene_tree.find(p);
                       return node.object.children.length > 0
                           || Object.keys(node.children).length > 0; })""",
                arg=paths,
                timeout=30_000,
            )
            children = page.evaluate(
                "Object.keys(viewer.scene_tree.find(['teleop']).children)"
            )
            assert {"master", "slave", "wall", "hand_force", "traces"} <= set(
                children
            ), children
            # the bodies move: the slave box's world position changes while it runs
            where = "viewer.scene_tree.find(['teleop','slave']).object.position.x"
            x0 = page.evaluate(where)
            page.wait_for_function(f"{where} !== {x0}", timeout=10_000)

            # open the control panel (dat.GUI starts closed), as a user would
            page.evaluate("document.querySelector('.dg.main > .close-button').click()")
            stiffness = _drag(page, "wall stiffness", 0.5)
            line = live.wait_for(r"set stiffness = .*in effect:", 20).string
            # the Context holds what the browser shows (the value went over the
            # websocket as text, so compare to its 6 printed digits)
            assert _in_effect(line)["stiffness"] == pytest.approx(stiffness, rel=1e-5)
            # half-way along [0, 8000] N/m, give or take the slider's pixel resolution
            assert abs(stiffness - 4000.0) < 0.05 * 8000.0

            delay = _drag(page, "delay Td", 0.5)
            line = live.wait_for(r"set delay = .*in effect:", 20).string
            assert _in_effect(line)["delay"] == pytest.approx(delay, abs=1e-9)
            assert abs(delay - 0.1) < 0.05 * 0.2, delay
            browser.close()
    finally:
        live.stop()
