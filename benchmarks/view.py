"""``python -m benchmarks.view``: how long `reflectfilter view` takes to show a scan.

Each run starts the command as a user does (``reflectfilter view SCAN --port 0 --timing``, a
process of its own) and stamps, from the moment it is started:

- *address*: the command prints its address, the scene is built and waiting for the page
  (the command's own ``--timing`` line says where its time went: imports, reading and
  splitting the scan, the scene);
- *first frame*: headless Chromium (software WebGL), told to open the page at that moment,
  draws the page's first frame (its scripts are loaded and run);
- *drawn*: the first frame that shows the cloud: a script put into the page reads frames back
  as they are drawn (one every 0.1 s: reading back stalls a software renderer) and stamps
  the first one whose pixels hold the valid points' grey and is not faded out; a screenshot
  afterwards confirms that the picture shows it.
  (Screenshots themselves are too slow in software WebGL to time the frame: 0.5-1.5 s each.)

Runs are *cold* (a fresh browser profile: nothing of the page cached, the first command
after a change of the sources: Python compiles them again) or *warm* (the same browser and
profile again, the sources compiled). The scan is the simulated ``paper-mirror`` scan,
filtered (not timed), unless one is given.
"""

from __future__ import annotations

import argparse
import base64
import io
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

#: The page's panel (right), the software-WebGL notice (top left) and the axes gizmo (bottom
#: left) are not the scene.
PANEL_PX, NOTICE_PX, GIZMO_PX = 360, (170, 330), 80
WINDOW = (1000, 700)

#: Put into the page before its own scripts: stamp the first animation frame (the page renders
#: in them), and the first frame, looked at every 0.1 s, that is shown (viser keeps its canvas
#: faint while it loads an environment map) and holds the valid points' grey on 2 % of its
#: pixels (every 7th pixel looked at). Reading the canvas back right after the frame's own
#: drawing, in the same task, sees that frame.
PAGE_CLOCK = """
(() => {
  const now = () => performance.timeOrigin + performance.now();
  const contexts = [];
  const getContext = HTMLCanvasElement.prototype.getContext;
  HTMLCanvasElement.prototype.getContext = function (kind, attrs) {
    const ctx = getContext.call(this, kind, attrs);
    if (ctx && (kind === "webgl2" || kind === "webgl")) contexts.push(ctx);
    return ctx;
  };
  let last = 0;
  const check = () => {
    if (now() - last < 100) return;  // reading back stalls a software renderer: 10 a second
    last = now();
    for (const gl of contexts) {
      const w = gl.drawingBufferWidth, h = gl.drawingBufferHeight;
      const opacity = gl.canvas.style.opacity;
      if (w < 100 || h < 100 || !(opacity === "" || parseFloat(opacity) >= 0.99)) continue;
      const bound = gl.getParameter(gl.FRAMEBUFFER_BINDING);
      gl.bindFramebuffer(gl.FRAMEBUFFER, null);
      const buf = new Uint8Array(w * h * 4);
      gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, buf);
      gl.bindFramebuffer(gl.FRAMEBUFFER, bound);
      let grey = 0, n = 0;
      for (let i = 0; i < buf.length; i += 4 * 7) {
        const r = buf[i], g = buf[i + 1], b = buf[i + 2];
        n += 1;
        if (Math.abs(r - g) < 10 && Math.abs(g - b) < 10 && r > 140 && r < 235) grey += 1;
      }
      if (grey > 0.02 * n) {
        window.__cloudShown = now();
        return;
      }
    }
  };
  const raf = window.requestAnimationFrame;
  window.requestAnimationFrame = function (cb) {
    return raf.call(window, (ts) => {
      cb(ts);
      if (window.__firstFrame === undefined) window.__firstFrame = now();
      if (window.__cloudShown === undefined) check();
    });
  };
})();
"""


class HeadlessPage:
    """One page of headless Chromium (software WebGL), driven over the DevTools protocol:
    screenshots are polled until the scene shows what one waits for, instead of guessing a
    fixed delay."""

    def __init__(self, browser: str, profile: Path, window: tuple[int, int] = WINDOW) -> None:
        (profile / "DevToolsActivePort").unlink(missing_ok=True)  # a former browser's
        self.proc = subprocess.Popen(
            [
                browser,
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--disable-quic",
                "--no-first-run",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--hide-scrollbars",
                "--use-gl=swiftshader",
                "--enable-unsafe-swiftshader",
                "--remote-debugging-port=0",
                f"--user-data-dir={profile}",
                f"--window-size={window[0]},{window[1]}",
                "about:blank",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        try:
            self._connect(profile)
        except BaseException:
            self.close()
            raise

    def _connect(self, profile: Path) -> None:
        port_file = profile / "DevToolsActivePort"
        deadline = time.monotonic() + 60
        while not (port_file.is_file() and port_file.read_text().count("\n") >= 1):
            if time.monotonic() > deadline or self.proc.poll() is not None:
                raise RuntimeError("chromium did not open its DevTools port")
            time.sleep(0.05)
        port = int(port_file.read_text().split()[0])
        import urllib.request

        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=30) as r:
            targets = json.loads(r.read())
        page = next(t for t in targets if t["type"] == "page")
        from websockets.sync.client import connect

        self.ws = connect(page["webSocketDebuggerUrl"], max_size=None)
        self.next_id = 0

    def call(self, method: str, **params: Any) -> dict[str, Any]:
        self.next_id += 1
        self.ws.send(json.dumps({"id": self.next_id, "method": method, "params": params}))
        while True:  # events come in between; skip them
            msg = json.loads(self.ws.recv(timeout=60))
            if msg.get("id") == self.next_id:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                result: dict[str, Any] = msg["result"]
                return result

    def screenshot(self) -> NDArray[np.uint8]:
        from PIL import Image

        data = base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])
        return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))

    def wait_for(self, ok: Any, timeout: float = 90.0) -> tuple[NDArray[np.uint8], float]:
        """Screenshots until ``ok(picture)``: the last picture, and the ``time.monotonic()``
        at which it was asked for (the last one's when time runs out)."""
        deadline = time.monotonic() + timeout
        while True:
            asked = time.monotonic()
            try:
                img = self.screenshot()
            except RuntimeError:  # the page is still being swapped in by the navigation
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.05)
                continue
            if ok(img) or time.monotonic() > deadline:
                return img, asked

    def click(self, x: float, y: float) -> None:
        """A left click at (x, y) CSS pixels, as a mouse gives it."""
        for kind in ("mouseMoved", "mousePressed", "mouseReleased"):
            self.call(
                "Input.dispatchMouseEvent",
                type=kind,
                x=x,
                y=y,
                button="none" if kind == "mouseMoved" else "left",
                buttons=0 if kind == "mouseReleased" or kind == "mouseMoved" else 1,
                clickCount=0 if kind == "mouseMoved" else 1,
            )

    def close(self) -> None:
        if hasattr(self, "ws"):
            self.ws.close()
        self.proc.terminate()
        try:
            self.proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


def chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


def scene_part(img: NDArray[np.uint8]) -> NDArray[np.int32]:
    """The 3D part of the picture, the panel, notice and gizmo painted white."""
    h, w, _ = img.shape
    view = img.astype(np.int32).copy()
    view[:, w - PANEL_PX :] = 255
    view[: NOTICE_PX[0], : NOTICE_PX[1]] = 255
    view[h - GIZMO_PX :, :GIZMO_PX] = 255
    return view


def greys(img: NDArray[np.uint8]) -> int:
    """Pixels of the valid points' grey (drawn lighter than #b0b0b0, neutral)."""
    v = scene_part(img)
    r, g, b = v[..., 0], v[..., 1], v[..., 2]
    neutral = (np.abs(r - g) < 10) & (np.abs(g - b) < 10)
    return int(np.count_nonzero(neutral & (r > 140) & (r < 235)))


def reds(img: NDArray[np.uint8]) -> int:
    """Pixels of the phantoms' red (#d62728)."""
    v = scene_part(img)
    r, g, b = v[..., 0], v[..., 1], v[..., 2]
    return int(np.count_nonzero((r > 150) & (r - g > 80) & (r - b > 80)))


def drawn(img: NDArray[np.uint8]) -> bool:
    """The cloud is on the picture: a good part of the scene in the valid points' grey."""
    h, w, _ = img.shape
    return bool(greys(img) > 0.02 * h * (w - PANEL_PX))


# --- the runs ----------------------------------------------------------------------------------


def default_scan(folder: Path) -> Path:
    """The simulated paper-mirror scan, filtered, with its objects JSON beside it."""
    from reflectfilter import Config, PreFilter
    from reflectfilter.io import write_scan
    from reflectfilter.sim import load_scene, simulate

    sim = simulate(load_scene("paper-mirror"), seed=0)
    result = PreFilter(Config()).process(sim.scan)
    path = folder / "paper-mirror.out.pcd"
    write_scan(path, result.labelled_scan(sim.scan))
    path.with_suffix(".json").write_text(json.dumps(result.objects_json()), encoding="utf-8")
    return path


def one_run(scan: Path, browser: str | None, profile: Path, env: dict[str, str]) -> dict[str, Any]:
    """One start of the command; the page opened in ``browser`` with ``profile`` (if any)."""
    page = HeadlessPage(browser, profile) if browser else None  # a browser already running
    if page is not None:
        page.call("Page.enable")  # without it, the script below is not put into new pages
        page.call("Page.addScriptToEvaluateOnNewDocument", source=PAGE_CLOCK)
    wall0, t0 = time.time(), time.monotonic()
    proc = subprocess.Popen(
        [sys.executable, "-m", "reflectfilter.cli", "view", str(scan), "--port", "0", "--timing"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        assert proc.stdout is not None and proc.stderr is not None
        line = proc.stdout.readline()
        t_addr = time.monotonic() - t0
        if not line.startswith("reflectfilter view: http://"):
            proc.kill()
            raise RuntimeError(f"view printed no address: {line!r} {proc.communicate()[1]!r}")
        timing = proc.stderr.readline().strip()
        out: dict[str, Any] = {"address_s": t_addr, "timing": timing}
        if page is not None:
            page.call("Page.navigate", url=line.split()[2])
            out |= _page_times(page, wall0)
        return out
    finally:
        proc.send_signal(2)  # Ctrl-C
        try:
            proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
        if page is not None:
            page.close()


def _page_times(page: HeadlessPage, wall0: float, timeout: float = 120.0) -> dict[str, Any]:
    """The page's stamps (seconds after ``wall0``), and a screenshot's word on the cloud."""

    def stamp(name: str) -> float | None:
        try:
            got = page.call("Runtime.evaluate", expression=f"window.{name}", returnByValue=True)
        except RuntimeError:  # the page is being swapped in by the navigation
            return None
        value = got["result"].get("value")
        return None if value is None else float(value) / 1000.0 - wall0

    deadline = time.monotonic() + timeout
    shown = None
    while shown is None and time.monotonic() < deadline:
        time.sleep(0.05)  # a cheap poll: screenshots of a software renderer take CPU from it
        shown = stamp("__cloudShown")
    img, _ = page.wait_for(drawn, timeout=30)
    return {
        "first_frame_s": stamp("__firstFrame"),
        "drawn_s": shown,
        "screenshot_shows_cloud": drawn(img),
        "screenshot": img,
    }


def picture(scan: Path | None, path: Path, browser: str) -> None:
    """The README's picture of the page: ``scan`` (default: the paper-mirror scan) in a
    larger window, the software-WebGL notice closed."""
    from PIL import Image

    from reflectfilter.view.model import load_view
    from reflectfilter.view.server import Viewer

    with tempfile.TemporaryDirectory(prefix="bench-view-") as tmp:
        viewer = Viewer(load_view([scan or default_scan(Path(tmp))]), port=0)
        page = HeadlessPage(browser, Path(tmp) / "profile", window=(1200, 960))
        try:
            page.call("Page.navigate", url=f"http://127.0.0.1:{viewer.server.get_port()}/")
            page.wait_for(drawn)
            close = "document.querySelector('.mantine-Notification-closeButton')?.click()"
            page.call("Runtime.evaluate", expression=close)
            time.sleep(1.0)
            img, _ = page.wait_for(drawn)
            Image.fromarray(img).save(path)
        finally:
            page.close()
            viewer.close()


def _touch_sources() -> None:
    """Make the next Python start compile the package's sources again (as after an install
    or a change): remove their compiled copies."""
    import reflectfilter

    root = Path(reflectfilter.__file__).resolve().parent
    for cache in root.rglob("__pycache__"):
        shutil.rmtree(cache, ignore_errors=True)


def run(
    scan: Path | None, runs: int, browser: str | None, screenshot: Path | None = None
) -> dict[str, Any]:
    env = dict(os.environ)
    # As a user's Python does: the first start compiles the sources and keeps them compiled.
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    with tempfile.TemporaryDirectory(prefix="bench-view-") as tmp:
        folder = Path(tmp)
        scan = scan or default_scan(folder)
        from reflectfilter.io import read_scan

        n = len(read_scan(scan))
        cold = []
        for k in range(runs):
            _touch_sources()
            cold.append(one_run(scan, browser, folder / f"cold-{k}", env))
        warm_profile = folder / "warm"
        if browser:
            one_run(scan, browser, warm_profile, env)  # fills the profile's cache
        warm = [one_run(scan, browser, warm_profile, env) for _ in range(runs)]
    for row in cold + warm:
        img = row.pop("screenshot", None)
    if screenshot is not None and img is not None:
        from PIL import Image

        Image.fromarray(img).save(screenshot)
    return {
        "scan": str(scan),
        "points": n,
        "browser": browser,
        "load_average": list(os.getloadavg()),
        "cold": cold,
        "warm": warm,
    }


def _summary(rows: list[dict[str, Any]], key: str) -> str:
    vals = [r[key] for r in rows if r.get(key) is not None]
    if not vals:
        return "—"
    return f"{statistics.median(vals):.2f} s (min {min(vals):.2f}, max {max(vals):.2f})"


def report(doc: dict[str, Any]) -> str:
    lines = [
        f"reflectfilter view: {doc['scan']} ({doc['points']:,} points), "
        f"load average {doc['load_average'][0]:.2f}, "
        + (
            f"browser {doc['browser']} (headless, software WebGL)"
            if doc["browser"]
            else "no browser"
        )
    ]
    for kind in ("cold", "warm"):
        rows = doc[kind]
        lines.append(
            f"{kind} ({len(rows)} runs): address printed {_summary(rows, 'address_s')}; "
            f"page's first frame {_summary(rows, 'first_frame_s')}; "
            f"cloud drawn {_summary(rows, 'drawn_s')}"
        )
        if any(r.get("screenshot_shows_cloud") is False for r in rows):
            lines.append("  a screenshot did NOT show the cloud after its stamp")
        lines.append(f"  the command's --timing of the last run: {rows[-1]['timing']}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.view", description=__doc__)
    p.add_argument("scan", nargs="?", type=Path, default=None, help="a filtered scan")
    p.add_argument("--runs", type=int, default=3, help="cold runs and warm runs each")
    p.add_argument("--no-browser", action="store_true", help="only the command's own time")
    p.add_argument("--json", type=Path, default=None, help="write every figure as JSON")
    p.add_argument(
        "--screenshot", type=Path, default=None, help="save the last run's picture (PNG)"
    )
    p.add_argument(
        "--picture", type=Path, default=None, help="only make the README's picture (PNG)"
    )
    a = p.parse_args(argv)
    browser = None if a.no_browser else chromium()
    if a.picture is not None:
        if browser is None:
            p.error("--picture needs chromium")
        picture(a.scan, a.picture, browser)
        return 0
    doc = run(a.scan, max(1, a.runs), browser, a.screenshot)
    print(report(doc))
    if a.json is not None:
        a.json.write_text(json.dumps(doc, indent=2), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
