"""A headless Chromium driven over the DevTools protocol, for tests that look at a web page as a user would.

Only the standard library and ``websockets`` (which viser depends on). :func:`chromium_path` is None when no
Chromium is installed; tests skip then.
"""

from __future__ import annotations

import base64
import json
import os
import re
import shutil
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path
from typing import Any

CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",  # needed as root
    "--disable-gpu",
    "--enable-unsafe-swiftshader",  # software WebGL without a GPU
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",  # without these, connections to the page are refused here
    "--disable-component-update",
    "--disable-sync",
    "--hide-scrollbars",
    "--mute-audio",
)


def chromium_path() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        found = shutil.which(name)
        if found:
            return found
    return "/usr/bin/chromium" if os.access("/usr/bin/chromium", os.X_OK) else None


class Browser:
    """One Chromium page of ``width`` x ``height`` CSS pixels (device scale 1)."""

    def __init__(self, executable: str, *, width: int = 1280, height: int = 720, start_timeout_s: float = 30.0) -> None:
        from websockets.sync.client import connect

        self.width, self.height = width, height
        self._dir = Path(tempfile.mkdtemp(prefix="respilot-chromium-"))
        self._log = (self._dir / "stderr.log").open("w")
        self._process = subprocess.Popen(
            [
                executable,
                *CHROMIUM_FLAGS,
                f"--user-data-dir={self._dir / 'profile'}",
                f"--window-size={width},{height}",
                "--remote-debugging-port=0",
                "about:blank",
            ],
            stdout=subprocess.DEVNULL,
            stderr=self._log,
        )
        endpoint = None
        deadline = time.monotonic() + start_timeout_s
        while endpoint is None:
            match = re.search(r"DevTools listening on ws://[^:]+:(\d+)/", (self._dir / "stderr.log").read_text())
            if match:
                endpoint = f"http://127.0.0.1:{match.group(1)}"
            elif self._process.poll() is not None or time.monotonic() > deadline:
                self.close()
                raise RuntimeError(f"chromium did not start: {(self._dir / 'stderr.log').read_text()[-2000:]}")
            else:
                time.sleep(0.05)
        with urllib.request.urlopen(f"{endpoint}/json/list", timeout=10) as response:
            page = next(t for t in json.load(response) if t["type"] == "page")
        self._socket = connect(page["webSocketDebuggerUrl"], max_size=None, open_timeout=10)
        self._id = 0
        self.call("Page.enable")
        self.call("Emulation.setDeviceMetricsOverride", width=width, height=height, deviceScaleFactor=1, mobile=False)

    def call(self, method: str, timeout_s: float = 60.0, **params: Any) -> dict[str, Any]:
        """One DevTools command; its result (events in between are dropped)."""
        self._id += 1
        self._socket.send(json.dumps({"id": self._id, "method": method, "params": params}))
        deadline = time.monotonic() + timeout_s
        while True:
            message = json.loads(self._socket.recv(timeout=max(deadline - time.monotonic(), 0.01)))
            if message.get("id") == self._id:
                if "error" in message:
                    raise RuntimeError(f"{method}: {message['error']}")
                return dict(message["result"])

    def open(self, url: str) -> None:
        self.call("Page.navigate", url=url)

    def evaluate(self, expression: str) -> Any:
        """The value of a JavaScript expression in the page."""
        result = self.call("Runtime.evaluate", expression=expression, returnByValue=True)
        return result["result"].get("value")

    def text(self) -> str:
        return str(self.evaluate("document.body ? document.body.innerText : ''"))

    def screenshot(self, path: Path) -> Any:
        """Save a PNG of the page to ``path`` and return it as an (H, W, 3) uint8 array."""
        import imageio.v3 as iio

        data = base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
        return iio.imread(data)[..., :3]

    def close(self) -> None:
        try:
            if hasattr(self, "_socket"):
                self._socket.close()
        finally:
            self._process.terminate()
            try:
                self._process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self._process.kill()
                self._process.wait(timeout=10)
            self._log.close()
            shutil.rmtree(self._dir, ignore_errors=True)
