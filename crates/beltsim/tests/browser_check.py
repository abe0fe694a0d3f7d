#!/usr/bin/env python3
"""Render a study's report.html in headless Chromium and print what the page shows, as JSON.

Usage: browser_check.py CHROMIUM REPORT.html

Drives Chromium over the DevTools protocol on a pipe (--remote-debugging-pipe: the browser
reads commands on fd 3 and writes replies on fd 4, NUL-terminated JSON), standard library only.
Prints {"errors": [...], "figures": [{"name", "width", "height"}...], "table": [[cells]...],
"title": "..."}: every console error, uncaught exception and browser log entry of level error
(a blocked or failed load included), the rendered size of every figure and picture, and the
text of the V_x table's cells.
"""

import json
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
import time

MEASURE = r"""
(async () => {
  await document.fonts.ready;
  const figs = [...document.querySelectorAll('figure.plot')].map(f => {
    const g = f.querySelector('svg, img');
    const r = g ? g.getBoundingClientRect() : {width: 0, height: 0};
    return {name: f.dataset.name, width: r.width, height: r.height};
  });
  const table = [...document.querySelectorAll('#vx-table tbody tr')].map(
    tr => [...tr.querySelectorAll('td')].map(td => td.textContent.trim()));
  const head = [...document.querySelectorAll('#vx-table thead th')].map(th => th.textContent.trim());
  return JSON.stringify({figures: figs, head: head, table: table, title: document.title,
                         scripts: document.scripts.length});
})()
"""


def main():
    chromium, report = sys.argv[1], pathlib.Path(sys.argv[2]).resolve()
    to_browser_r, to_browser_w = os.pipe()
    from_browser_r, from_browser_w = os.pipe()

    def fds():
        os.dup2(to_browser_r, 3)
        os.dup2(from_browser_w, 4)

    profile = tempfile.mkdtemp(prefix="beltsim-chromium-")
    proc = subprocess.Popen(
        [chromium, "--headless", "--no-sandbox", "--disable-gpu",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--no-first-run", "--no-default-browser-check", "--remote-debugging-pipe",
         "--user-data-dir=" + profile, "about:blank"],
        preexec_fn=fds, pass_fds=(3, 4),
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(to_browser_r)
    os.close(from_browser_w)
    out = os.fdopen(to_browser_w, "wb", buffering=0)
    inp = os.fdopen(from_browser_r, "rb", buffering=0)
    buf = b""
    events = []
    next_id = [0]
    deadline = time.time() + 120

    def read_message():
        nonlocal buf
        while b"\0" not in buf:
            if time.time() > deadline:
                raise TimeoutError("Chromium did not answer within 120 s")
            chunk = inp.read(65536)
            if not chunk:
                raise EOFError("Chromium closed its DevTools pipe")
            buf += chunk
        msg, _, buf = buf.partition(b"\0")
        return json.loads(msg)

    def send(method, params=None, session=None):
        next_id[0] += 1
        m = {"id": next_id[0], "method": method, "params": params or {}}
        if session:
            m["sessionId"] = session
        out.write(json.dumps(m).encode() + b"\0")
        while True:
            r = read_message()
            if r.get("id") == next_id[0]:
                if "error" in r:
                    raise RuntimeError(f"{method}: {r['error']}")
                return r.get("result", {})
            events.append(r)

    def wait_event(name):
        for i, e in enumerate(events):
            if e.get("method") == name:
                return events.pop(i)
        while True:
            e = read_message()
            if e.get("method") == name:
                return e
            events.append(e)

    errors = []
    try:
        target = send("Target.createTarget", {"url": "about:blank"})["targetId"]
        session = send("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        for domain in ("Runtime", "Log", "Page"):
            send(domain + ".enable", session=session)
        send("Page.navigate", {"url": report.as_uri()}, session=session)
        wait_event("Page.loadEventFired")
        r = send("Runtime.evaluate", {"expression": MEASURE, "awaitPromise": True,
                                      "returnByValue": True}, session=session)
        page = json.loads(r["result"]["value"])
        # Let late messages (a font decode, a blocked load) arrive.
        send("Runtime.evaluate", {"expression": "new Promise(r => setTimeout(r, 300))",
                                  "awaitPromise": True}, session=session)
        for e in events:
            m, p = e.get("method"), e.get("params", {})
            if m == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
                errors.append("console: " + " ".join(str(a.get("value", a.get("description")))
                                                     for a in p.get("args", [])))
            elif m == "Runtime.exceptionThrown":
                errors.append("exception: " + json.dumps(p.get("exceptionDetails", {}))[:500])
            elif m == "Log.entryAdded" and p.get("entry", {}).get("level") == "error":
                errors.append("log: " + p["entry"].get("text", ""))
        page["errors"] = errors
        print(json.dumps(page))
        try:
            send("Browser.close")
        except (EOFError, RuntimeError):
            pass
    finally:
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        shutil.rmtree(profile, ignore_errors=True)


if __name__ == "__main__":
    main()
