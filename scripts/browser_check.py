#!/usr/bin/env python3
"""Opens an armctl report.html in headless Chromium and checks it the way a person would use it.

Drives Chromium over the DevTools protocol (pip package `websocket-client`), independently of the page's own code:
  * no console errors and no uncaught exceptions while loading and using the page;
  * every figure is present (an inline SVG with drawn content; count >= --min-figures and equal to the page's own
    count);
  * run reports: pressing Play advances the animation, Pause stops it, and moving the time slider moves the arm
    (the link end points change); a hover over a figure shows a read-out;
  * sweep reports: hovering a heatmap cell names its runs, and the run-id box updates the re-run command;
  * the file needs no network (no http(s) URL is loaded) and is under --max-bytes;
  * saves a full-page screenshot (--screenshot PNG).

Usage: browser_check.py REPORT.html --screenshot OUT.png [--kind run|sweep] [--min-figures N]
"""
import argparse
import base64
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import urllib.request

import websocket  # websocket-client

FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
    "--hide-scrollbars",
    "--window-size=1400,1000",
    # Chromium 111 and later refuse DevTools websockets whose Origin header they were not told about (403); this
    # flag lets every origin in, and the client below also sends none, so both old and new versions accept us.
    "--remote-allow-origins=*",
]


class Page:
    def __init__(self, ws_url):
        self.ws = websocket.create_connection(ws_url, timeout=30, suppress_origin=True)
        self.next_id = 0
        self.events = []

    def call(self, method, **params):
        self.next_id += 1
        mid = self.next_id
        self.ws.send(json.dumps({"id": mid, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv())
            if msg.get("id") == mid:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})
            self.events.append(msg)

    def eval(self, expr):
        r = self.call("Runtime.evaluate", expression=expr, returnByValue=True, awaitPromise=True)
        if "exceptionDetails" in r:
            raise RuntimeError(f"evaluating {expr!r}: {r['exceptionDetails']}")
        return r["result"].get("value")

    def drain(self, seconds):
        end = time.time() + seconds
        self.ws.settimeout(0.05)
        while time.time() < end:
            try:
                self.events.append(json.loads(self.ws.recv()))
            except websocket.WebSocketTimeoutException:
                pass
        self.ws.settimeout(30)


def chromium():
    for name in ("chromium", "chromium-browser", "google-chrome", "chrome"):
        p = shutil.which(name)
        if p:
            return p
    sys.exit("no Chromium found (Debian: apt-get install chromium)")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("report")
    ap.add_argument("--screenshot", required=True)
    ap.add_argument("--kind", default="run", choices=["run", "sweep"])
    ap.add_argument("--min-figures", type=int, default=1)
    ap.add_argument("--max-bytes", type=int, default=2_000_000)
    args = ap.parse_args()

    path = os.path.abspath(args.report)
    size = os.path.getsize(path)
    html = open(path, encoding="utf-8").read()
    failures = []

    def check(cond, what):
        print(("ok   " if cond else "FAIL ") + what)
        if not cond:
            failures.append(what)

    check(size < args.max_bytes, f"file size {size} bytes < {args.max_bytes}")
    external = re.findall(r'(?:src|href)\s*=\s*"(https?:[^"]*)"', html)
    check(not external, f"no external resources ({external[:3]})")

    profile = tempfile.mkdtemp(prefix="armctl-chromium-")
    proc = subprocess.Popen(
        [chromium(), *FLAGS, f"--user-data-dir={profile}", "--remote-debugging-port=0", "about:blank"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        port = None
        t0 = time.time()
        while time.time() - t0 < 60:
            line = proc.stderr.readline()
            m = re.search(r"DevTools listening on ws://[^:]+:(\d+)/", line or "")
            if m:
                port = int(m.group(1))
                break
            if proc.poll() is not None:
                break
        if port is None:
            sys.exit("Chromium did not start its DevTools endpoint")
        version = json.load(urllib.request.urlopen(f"http://127.0.0.1:{port}/json/version"))
        print(f"browser: {version.get('Browser', '?')} (protocol {version.get('Protocol-Version', '?')})")
        targets = json.load(urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list"))
        page_target = next(t for t in targets if t.get("type") == "page")
        p = Page(page_target["webSocketDebuggerUrl"])
        for domain in ("Runtime", "Log", "Page", "Network"):
            p.call(f"{domain}.enable")
        p.call("Page.navigate", url="file://" + path)
        t0 = time.time()
        while time.time() - t0 < 30:
            if p.eval("document.readyState") == "complete" and p.eval("!!window.armctlReport"):
                break
            time.sleep(0.1)
        p.drain(0.5)

        n = p.eval("document.querySelectorAll('figure svg.chart').length")
        declared = p.eval("window.armctlReport ? window.armctlReport.figures : -1")
        drawn = p.eval(
            "Array.from(document.querySelectorAll('figure svg.chart')).filter(function (s) {"
            " return s.querySelector('polyline[points]:not([points=\"\"]), rect.cell'); }).length"
        )
        check(n >= args.min_figures, f"{n} figures present (at least {args.min_figures})")
        check(n == declared, f"figure count matches the page's own count ({declared})")
        check(drawn == n, f"every figure has drawn content ({drawn} of {n})")

        if args.kind == "run":
            frames = p.eval("window.armctlReport.frames")
            check(frames > 10, f"animation has {frames} frames")
            f0 = p.eval("window.armctlReport.frame")
            before = p.eval("document.getElementById('time').textContent")
            p.eval("document.getElementById('play').click()")
            p.drain(1.0)
            f1 = p.eval("window.armctlReport.frame")
            playing = p.eval("window.armctlReport.playing")
            check(playing and f1 > f0, f"Play advances the animation (frame {f0} -> {f1})")
            check(p.eval("document.getElementById('time').textContent") != before, "the time read-out moves")
            p.eval("document.getElementById('play').click()")
            fa = p.eval("window.armctlReport.frame")
            p.drain(0.4)
            fb = p.eval("window.armctlReport.frame")
            check(fa == fb and not p.eval("window.armctlReport.playing"), "Pause stops it")
            link = "Array.from(document.querySelectorAll('#arm line.link')).map(function (l) {" \
                   "return l.getAttribute('x2') + ',' + l.getAttribute('y2'); }).join(' ')"
            a = p.eval(link)
            p.eval(
                "(function(){var s=document.getElementById('slider');"
                "s.value=String(Math.floor(+s.max*0.37)); s.dispatchEvent(new Event('input'));})()"
            )
            b = p.eval(link)
            fs = p.eval("window.armctlReport.frame")
            want = p.eval("Math.floor(+document.getElementById('slider').max*0.37)")
            check(a != b and fs == want, f"the slider moves the arm (frame {fs}, link ends {a[-40:]} -> {b[-40:]})")
            box = p.eval(
                "(function(){var s=document.querySelector('figure svg.chart'); s.scrollIntoView({block:'center'});"
                "var r=s.getBoundingClientRect();"
                "return [r.left + r.width*0.5, r.top + r.height*0.5];})()"
            )
            p.call("Input.dispatchMouseEvent", type="mouseMoved", x=box[0], y=box[1])
            p.drain(0.2)
            tip = p.eval("document.getElementById('tip').style.display + '|' + document.getElementById('tip').textContent")
            check(tip.startswith("block|") and "=" in tip, f"hovering a figure shows a read-out ({tip[:60]!r})")
        else:
            cells = p.eval("document.querySelectorAll('rect.cell').length")
            if cells:
                title = p.eval("document.querySelector('rect.cell title').textContent")
                check("runs" in title and "--only" in title, f"heatmap cells name their runs ({title[:70]!r})")
            p.eval(
                "(function(){var i=document.getElementById('runid'); i.value='3';"
                " i.dispatchEvent(new Event('input'));})()"
            )
            cmd = p.eval("document.getElementById('rerun').textContent")
            check("--only 3" in cmd, f"the run-id box gives the re-run command ({cmd!r})")

        height = p.eval("Math.ceil(document.documentElement.scrollHeight)")
        p.call("Emulation.setDeviceMetricsOverride", width=1400, height=min(int(height), 6000),
               deviceScaleFactor=1, mobile=False)
        p.drain(0.3)
        shot = p.call("Page.captureScreenshot", format="png", captureBeyondViewport=True)
        with open(args.screenshot, "wb") as f:
            f.write(base64.b64decode(shot["data"]))
        print(f"saved screenshot {args.screenshot}")

        p.drain(0.2)
        errors = []
        requests = []
        for e in p.events:
            m, prm = e.get("method"), e.get("params", {})
            if m == "Runtime.exceptionThrown":
                errors.append(prm["exceptionDetails"].get("text", "") + " " +
                              str(prm["exceptionDetails"].get("exception", {}).get("description", "")))
            elif m == "Runtime.consoleAPICalled" and prm.get("type") in ("error", "assert"):
                errors.append(" ".join(str(a.get("value", a.get("description", ""))) for a in prm.get("args", [])))
            elif m == "Log.entryAdded" and prm["entry"].get("level") == "error":
                errors.append(prm["entry"].get("text", ""))
            elif m == "Network.requestWillBeSent":
                url = prm["request"]["url"]
                if not url.startswith(("file:", "data:", "about:")):
                    requests.append(url)
        check(not errors, f"no console errors ({errors[:3]})")
        check(not requests, f"no network requests ({requests[:3]})")
    finally:
        proc.kill()
        proc.wait()
        shutil.rmtree(profile, ignore_errors=True)
    if failures:
        print(f"{len(failures)} check(s) failed")
        return 1
    print("all browser checks passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
