#!/usr/bin/env python3
"""Open a Rerun recording in the Rerun web viewer (the one the rerun-sdk 0.36.3 wheel ships) in
headless Chromium, with software WebGL, and write a screenshot once the data has loaded.

    rrd_screenshot.py RRD OUT.png [--size 1600x1000] [--timeout 180] [--chromium chromium]
                      [--min-wait 60] [--click X,Y]...

--min-wait is the least time (s) to wait before the page counts as loaded: the web viewer
keeps taking in a recording for a while after it first draws (its "Latency" in the top bar),
and a frame drawn meanwhile may show part of the data. --click clicks the page at (X, Y)
pixels once the data has loaded (e.g. on a tab), in order, and waits for the page to settle
again before the screenshot.

Run it with the virtual environment's Python (`.venv/bin/python`, which has rerun-sdk and
Pillow). The viewer and the browser listen on 127.0.0.1 only, on free ports; the browser runs
with a fresh profile and no background networking. "Loaded" means: the page has drawn more
than the loading screen (enough distinct colours) and four screenshots 3 s apart are the same.

Exits 0 having written OUT.png, or 1 naming what went wrong.
"""
import base64
import io
import json
import os
import shutil
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import time
import urllib.parse
import urllib.request
from pathlib import Path

from PIL import Image


def fail(msg):
    print(f"rrd_screenshot: {msg}", file=sys.stderr)
    sys.exit(1)


def free_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


class DevTools:
    """A minimal Chrome DevTools Protocol client over a WebSocket (RFC 6455, text frames)."""

    def __init__(self, ws_url):
        u = urllib.parse.urlparse(ws_url)
        self.sock = socket.create_connection((u.hostname, u.port), timeout=60)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall(
            (f"GET {u.path} HTTP/1.1\r\nHost: {u.hostname}:{u.port}\r\nUpgrade: websocket\r\n"
             f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
             "Sec-WebSocket-Version: 13\r\n\r\n").encode())
        head = b""
        while b"\r\n\r\n" not in head:
            chunk = self.sock.recv(4096)
            if not chunk:
                raise OSError("DevTools closed the connection during the handshake")
            head += chunk
        if b" 101 " not in head.split(b"\r\n", 1)[0]:
            raise OSError(f"DevTools refused the WebSocket: {head[:200]!r}")
        self.buf = head.split(b"\r\n\r\n", 1)[1]
        self.next_id = 0

    def _recv_exact(self, n):
        while len(self.buf) < n:
            chunk = self.sock.recv(1 << 20)
            if not chunk:
                raise OSError("DevTools closed the connection")
            self.buf += chunk
        out, self.buf = self.buf[:n], self.buf[n:]
        return out

    def _recv_message(self):
        data = b""
        while True:
            b0, b1 = self._recv_exact(2)
            n = b1 & 0x7F
            if n == 126:
                n = struct.unpack(">H", self._recv_exact(2))[0]
            elif n == 127:
                n = struct.unpack(">Q", self._recv_exact(8))[0]
            payload = self._recv_exact(n)
            if b0 & 0x0F == 0x8:
                raise OSError("DevTools closed the WebSocket")
            data += payload
            if b0 & 0x80:
                return data

    def call(self, method, **params):
        self.next_id += 1
        msg = json.dumps({"id": self.next_id, "method": method, "params": params}).encode()
        mask = os.urandom(4)
        n = len(msg)
        header = bytes([0x81])
        if n < 126:
            header += bytes([0x80 | n])
        elif n < 1 << 16:
            header += bytes([0x80 | 126]) + struct.pack(">H", n)
        else:
            header += bytes([0x80 | 127]) + struct.pack(">Q", n)
        self.sock.sendall(header + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(msg)))
        while True:
            reply = json.loads(self._recv_message())
            if reply.get("id") == self.next_id:
                if "error" in reply:
                    raise OSError(f"{method}: {reply['error']}")
                return reply.get("result", {})


def wait_for(pred, timeout, what):
    end = time.time() + timeout
    while time.time() < end:
        v = pred()
        if v:
            return v
        time.sleep(0.2)
    fail(f"timed out waiting for {what}")


def main():
    args = sys.argv[1:]
    if len(args) < 2:
        fail("usage: rrd_screenshot.py RRD OUT.png [--size WxH] [--timeout S] [--chromium BIN]")
    rrd, out = Path(args[0]), Path(args[1])

    def opt(name, default):
        return args[args.index(name) + 1] if name in args else default

    width, height = (int(v) for v in opt("--size", "1600x1000").split("x"))
    timeout = float(opt("--timeout", "180"))
    min_wait = float(opt("--min-wait", "60"))
    clicks = [tuple(float(v) for v in args[i + 1].split(","))
              for i, a in enumerate(args) if a == "--click"]
    chromium = shutil.which(opt("--chromium", "chromium")) or shutil.which("chromium-browser")
    if chromium is None:
        fail("no chromium on PATH (Debian: apt-get install chromium)")
    if not rrd.is_file():
        fail(f"{rrd}: no such recording")
    rerun = Path(sys.executable).with_name("rerun")
    if not rerun.exists():
        fail(f"{rerun}: not found; run with the Python of a venv that has rerun-sdk==0.36.3")

    grpc, web, devtools = free_port(), free_port(), free_port()
    tmp = Path(tempfile.mkdtemp(prefix="rrd-shot-"))
    env = dict(os.environ, RERUN_ANALYTICS="0")
    server = subprocess.Popen(
        [str(rerun), str(rrd), "--serve-web", "--bind", "127.0.0.1", "--port", str(grpc),
         "--web-viewer-port", str(web)],
        stdout=open(tmp / "server.log", "w"), stderr=subprocess.STDOUT, env=env,
        start_new_session=True)
    browser = None
    try:
        wait_for(lambda: "Hosting a web-viewer" in (tmp / "server.log").read_text(), 60,
                 "the Rerun web viewer to start")
        browser = subprocess.Popen(
            [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--use-gl=angle",
             "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             "--no-first-run", "--no-default-browser-check", f"--user-data-dir={tmp / 'profile'}",
             f"--window-size={width},{height}", "--remote-debugging-address=127.0.0.1",
             f"--remote-debugging-port={devtools}", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=open(tmp / "browser.log", "w"),
            start_new_session=True)

        def page():
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{devtools}/json/list", timeout=2) as r:
                    pages = [p for p in json.load(r) if p.get("type") == "page"]
                    return pages[0]["webSocketDebuggerUrl"] if pages else None
            except OSError:
                return None

        cdp = DevTools(wait_for(page, 60, "headless Chromium's DevTools"))
        cdp.call("Emulation.setDeviceMetricsOverride", width=width, height=height,
                 deviceScaleFactor=1, mobile=False)
        proxy = urllib.parse.quote(f"rerun+http://127.0.0.1:{grpc}/proxy", safe="")
        cdp.call("Page.navigate", url=f"http://127.0.0.1:{web}/?url={proxy}")

        def shot():
            png = base64.b64decode(cdp.call("Page.captureScreenshot", format="png")["data"])
            img = Image.open(io.BytesIO(png)).convert("RGB")
            colours = len(img.resize((width // 4, height // 4)).getcolors(1 << 20) or [])
            return png, colours

        def click(x, y):
            # Each event a few frames apart: the viewer (egui) reads input once per frame, and
            # a frame takes a while in software WebGL.
            for kind in ("mouseMoved", "mousePressed", "mouseReleased"):
                extra = {"button": "left", "clickCount": 1} if kind != "mouseMoved" else {}
                cdp.call("Input.dispatchMouseEvent", type=kind, x=x, y=y, **extra)
                time.sleep(1.0)

        start, last, steady = time.time(), None, 0
        clicked, before, tries = None, None, 0
        while time.time() - start < timeout:
            time.sleep(3)
            png, colours = shot()
            # The loading screen has a handful of colours; the viewer with plots has hundreds.
            steady = steady + 1 if colours > 200 and png == last else 0
            if steady >= 3 and time.time() - start > min_wait:
                if clicked is not None and png == before and tries < 3:
                    tries += 1  # the click changed nothing (the viewer was busy): again
                    click(*clicked)
                    last = None
                    continue
                if clicks:
                    clicked, before, tries = clicks.pop(0), png, 0
                    click(*clicked)
                    last = None
                    continue
                out.write_bytes(png)
                print(f"rrd_screenshot: {out} ({width}x{height}, {colours} colours, "
                      f"{time.time() - start:.0f} s)")
                return
            last = png if colours > 200 else None
        if last is not None:
            out.write_bytes(last)
            fail(f"the page kept changing for {timeout:.0f} s; wrote the last screenshot to {out}")
        fail(f"the viewer drew nothing but its loading screen in {timeout:.0f} s "
             f"(logs in {tmp})")
    finally:
        for p in (browser, server):
            if p is not None:
                try:
                    os.killpg(p.pid, signal.SIGTERM)
                    p.wait(timeout=10)
                except (ProcessLookupError, subprocess.TimeoutExpired):
                    os.killpg(p.pid, signal.SIGKILL)
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
