"""A headless browser for the viewer tests: Chromium over the DevTools protocol, and a bare
websocket client that joins a Meshcat server (:func:`join_scene`).

``--screenshot`` with ``--virtual-time-budget`` is enough for a page that only animates (the
offline replay), but a page fed by a live websocket needs real time to pass and a program check
of what it holds: :class:`Browser` opens a URL, waits for a JavaScript condition, evaluates
expressions and takes screenshots (the protocol over tornado's websocket client, which the
Meshcat server already needs). Software GL (swiftshader), so it runs on a machine without GPU.
"""

from __future__ import annotations

import asyncio
import base64
import json
import re
import shutil
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path

CHROMIUM_FLAGS = (
    "--headless", "--no-sandbox", "--use-gl=swiftshader", "--enable-unsafe-swiftshader",
    "--no-first-run", "--disable-background-networking", "--disable-component-update",
    "--disable-sync", "--hide-scrollbars", "--mute-audio",
)


def chromium_exe() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        exe = shutil.which(name)
        if exe:
            return exe
    return None


class Browser:
    """One headless Chromium with one page. Use as a context manager.

    Args:
        exe: the Chromium executable. width, height: the window [px].
        timeout_s: how long to wait for Chromium to start and for each protocol call.
    """

    def __init__(self, exe: str, width: int = 960, height: int = 540,
                 timeout_s: float = 60.0) -> None:
        # Chromium's helper processes may still write the profile while it is removed
        self._profile = tempfile.TemporaryDirectory(ignore_cleanup_errors=True)
        self.timeout_s = timeout_s
        self.proc = subprocess.Popen(
            [exe, *CHROMIUM_FLAGS, f"--window-size={width},{height}",
             f"--user-data-dir={self._profile.name}", "--remote-debugging-port=0",
             "about:blank"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        port = None
        t0 = time.monotonic()
        while port is None and time.monotonic() - t0 < timeout_s:
            line = self.proc.stderr.readline()
            if not line and self.proc.poll() is not None:
                break
            m = re.search(r"DevTools listening on ws://[^:]+:(\d+)/", line)
            if m:
                port = int(m.group(1))
        if port is None:
            self.close()
            raise RuntimeError("chromium did not start its DevTools endpoint")
        pages = json.loads(urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list",
                                                  timeout=timeout_s).read())
        ws_url = next(p["webSocketDebuggerUrl"] for p in pages if p["type"] == "page")
        self.loop = asyncio.new_event_loop()
        self._id = 0
        self.ws = self.loop.run_until_complete(self._connect(ws_url))
        self.call("Emulation.setDeviceMetricsOverride",
                  {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": False})

    async def _connect(self, url: str):
        from tornado.websocket import websocket_connect

        return await websocket_connect(url, max_message_size=64 * 2**20)

    async def _call(self, method: str, params: dict | None = None) -> dict:
        self._id += 1
        mid = self._id
        await self.ws.write_message(json.dumps({"id": mid, "method": method,
                                                "params": params or {}}))
        while True:
            msg = await asyncio.wait_for(self.ws.read_message(), self.timeout_s)
            if msg is None:
                raise RuntimeError("chromium closed the DevTools connection")
            data = json.loads(msg)
            if data.get("id") == mid:
                if "error" in data:
                    raise RuntimeError(f"{method}: {data['error']}")
                return data.get("result", {})

    def call(self, method: str, params: dict | None = None) -> dict:
        return self.loop.run_until_complete(self._call(method, params))

    def open(self, url: str) -> None:
        self.call("Page.enable")
        self.call("Page.navigate", {"url": url})

    def evaluate(self, expression: str):
        """The value of a JavaScript expression in the page (None if it threw)."""
        r = self.call("Runtime.evaluate", {"expression": expression, "returnByValue": True})
        if "exceptionDetails" in r:
            return None
        return r.get("result", {}).get("value")

    def wait_for(self, expression: str, timeout_s: float = 20.0, poll_s: float = 0.05) -> float:
        """Seconds until ``expression`` is truthy in the page; TimeoutError after
        ``timeout_s``."""
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout_s:
            if self.evaluate(expression):
                return time.monotonic() - t0
            time.sleep(poll_s)
        raise TimeoutError(f"not true within {timeout_s:g} s: {expression}")

    def screenshot(self, path: str | Path) -> Path:
        data = self.call("Page.captureScreenshot", {"format": "png"})["data"]
        path = Path(path)
        path.write_bytes(base64.b64decode(data))
        return path

    def close(self) -> None:
        ws = getattr(self, "ws", None)
        if ws is not None:
            ws.close()
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        loop = getattr(self, "loop", None)
        if loop is not None:
            loop.close()
        self._profile.cleanup()

    def __enter__(self) -> Browser:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


#: JavaScript: the meshes under a Meshcat path that exist and are drawn (every ancestor visible,
#: scale not vanishing); ``names`` are the path components below /meshcat.
MESHES_UNDER = """
(function(path) {
  let node = viewer.scene_tree;
  for (const name of path) { node = node.children[name]; if (!node) return -1; }
  let n = 0;
  node.object.traverse(o => {
    if (!o.isMesh) return;
    let drawn = true;
    for (let p = o; p; p = p.parent) {
      if (!p.visible || Math.min(Math.abs(p.scale.x), Math.abs(p.scale.y),
                                 Math.abs(p.scale.z)) < 1e-3) { drawn = false; break; }
    }
    if (drawn) n++;
  });
  return n;
})(%s)
"""


def meshes_under(browser: Browser, *names: str) -> int:
    """How many drawn meshes the page's Meshcat scene holds below /meshcat/<names...>."""
    return browser.evaluate(MESHES_UNDER % json.dumps(["meshcat", *names]))


def join_scene(web_url: str, quiet_s: float = 0.5, timeout_s: float = 20.0):
    """What a browser joining a Meshcat server now receives: connect to its websocket, read
    until the server is quiet for ``quiet_s``. Returns (decoded commands in order, seconds from
    the connection to the last command)."""
    import umsgpack
    from tornado.websocket import websocket_connect

    ws_url = re.sub(r"^http", "ws", web_url.split("/static")[0]) + "/"

    async def run():
        ws = await asyncio.wait_for(websocket_connect(ws_url, max_message_size=64 * 2**20),
                                    timeout_s)
        t0 = time.monotonic()
        out, t_last = [], 0.0
        try:
            while True:
                try:
                    msg = await asyncio.wait_for(ws.read_message(), quiet_s)
                except TimeoutError:
                    break
                if msg is None:
                    break
                out.append(umsgpack.unpackb(msg))
                t_last = time.monotonic() - t0
                if t_last > timeout_s:
                    break
        finally:
            ws.close()
        return out, t_last

    loop = asyncio.new_event_loop()
    try:
        return loop.run_until_complete(run())
    finally:
        loop.close()
