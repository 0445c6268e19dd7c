#!/usr/bin/env python3
"""The live view's page in headless Chromium (docs/live-view.md).

  test_live_view_page.py --elbowd PATH [--screenshot OUT.png]

Starts elbowd --simulate --http on a free loopback port, waits until the simulated wearer is
tracking, loads the page in headless Chromium at a phone's width (360 px), reads the live DOM over
the DevTools pipe once rows have arrived (--dump-dom dumps at the load event, before the first
event; a virtual-time budget never ends while an event stream is open), and checks that it shows the live state: the state hint elbowd's /status gives, both
angles as numbers, the quality, and the rows' time. Exit 77 (skip) without chromium.
"""
import argparse
import base64
import fcntl
import json
import os
import re
import select
import shutil
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(__file__))
from live_view_common import Elbowd  # noqa: E402

HINTS = {"zeroing": "hold still", "calibrating": "move your arm", "tracking": "tracking"}
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--disable-extensions", "--hide-scrollbars", "--window-size=360,1400"]


def chromium_binary():
    for name in ("chromium", "chromium-browser"):
        path = shutil.which(name)
        if path:
            return path
    return None


class Chromium:
    """Headless Chromium driven over its DevTools pipe (--remote-debugging-pipe: commands on fd 3,
    replies and events on fd 4, NUL-separated JSON), so the test reads the live DOM when the rows
    have arrived instead of at the load event (--dump-dom's moment, before the first event)."""

    def __init__(self, binary, url, profile):
        cmd_r, self.cmd_w = os.pipe()
        self.out_r, out_w = os.pipe()
        keep = [fcntl.fcntl(cmd_r, fcntl.F_DUPFD, 10), fcntl.fcntl(out_w, fcntl.F_DUPFD, 10)]

        def child_fds():
            os.dup2(keep[0], 3)
            os.dup2(keep[1], 4)

        self.proc = subprocess.Popen([binary] + CHROMIUM_FLAGS + ["--user-data-dir=" + profile,
                                                                 "--remote-debugging-pipe", url],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                     preexec_fn=child_fds, pass_fds=(3, 4))
        for fd in [cmd_r, out_w] + keep:
            os.close(fd)
        self.next_id = 0
        self.buf = b""
        self.session = None
        targets = self.call("Target.getTargets")["targetInfos"]
        page = [t for t in targets if t["type"] == "page"][0]
        self.session = self.call("Target.attachToTarget", {"targetId": page["targetId"], "flatten": True})["sessionId"]
        # A phone's screen (headless windows are at least 500 px wide).
        self.call("Emulation.setDeviceMetricsOverride", {"width": 360, "height": 1400, "deviceScaleFactor": 1,
                                                         "mobile": True})

    def call(self, method, params=None, timeout=30):
        self.next_id += 1
        msg = {"id": self.next_id, "method": method, "params": params or {}}
        if self.session and not method.startswith(("Target.", "Browser.")):
            msg["sessionId"] = self.session
        os.write(self.cmd_w, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while True:
            while b"\0" in self.buf:
                raw, _, self.buf = self.buf.partition(b"\0")
                reply = json.loads(raw)
                if reply.get("id") == self.next_id:
                    if "error" in reply:
                        raise RuntimeError("%s: %s" % (method, reply["error"]))
                    return reply["result"]
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self.out_r], [], [], left)[0]:
                raise RuntimeError("chromium did not answer %s within %d s" % (method, timeout))
            chunk = os.read(self.out_r, 1 << 16)
            if not chunk:
                raise RuntimeError("chromium closed its DevTools pipe")
            self.buf += chunk

    def evaluate(self, expression):
        return self.call("Runtime.evaluate", {"expression": expression, "returnByValue": True})["result"].get("value")

    def close(self):
        try:
            self.call("Browser.close", timeout=10)
        except RuntimeError:
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        os.close(self.cmd_w)
        os.close(self.out_r)


def text_of(dom, element_id):
    m = re.search(r'id="%s"[^>]*>([^<]*)<' % re.escape(element_id), dom)
    return m.group(1).strip() if m else None


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--elbowd", required=True)
    ap.add_argument("--screenshot", help="also save a 360 px wide screenshot here")
    args = ap.parse_args()
    chromium = chromium_binary()
    if chromium is None:
        print("skip: no chromium (apt-get install chromium; scripts/install-deps.sh installs it)")
        return 77

    failures = []

    def check(cond, what):
        print(("ok   " if cond else "FAIL ") + what)
        if not cond:
            failures.append(what)

    d = Elbowd(args.elbowd, [])
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and d.status()["state"] != "tracking":
            time.sleep(0.5)
        check(d.status()["state"] == "tracking", "the simulated wearer is tracking before the page loads")
        url = "http://127.0.0.1:%d/" % d.port
        with tempfile.TemporaryDirectory(prefix="elbowd-chromium-") as profile:
            browser = Chromium(chromium, url, profile)
            try:
                # The live DOM, once the page shows rows (at most 30 s: a loaded machine is slow).
                deadline = time.monotonic() + 30
                dom = ""
                while time.monotonic() < deadline:
                    dom = browser.evaluate("document.documentElement.outerHTML") or ""
                    if (text_of(dom, "t") or "—") != "—" and (text_of(dom, "flexion") or "—") != "—":
                        break
                    time.sleep(0.25)
                width = browser.evaluate("[window.innerWidth, document.documentElement.scrollWidth]")
                check(width[0] == 360 and width[1] <= 360,
                      "nothing wider than a 360 px phone screen (viewport %d, content %d px)" % tuple(width))
                if args.screenshot:
                    png = browser.call("Page.captureScreenshot", {"format": "png"})["data"]
                    with open(args.screenshot, "wb") as f:
                        f.write(base64.b64decode(png))
                    print("screenshot: %s" % args.screenshot)
            finally:
                browser.close()
        state = d.status()["state"]
        hint = text_of(dom, "state-hint")
        check(hint == HINTS[state], "the page shows the state hint %r (%r)" % (HINTS[state], hint))
        check(text_of(dom, "state") == state, "the page shows the state %r (%r)" % (state, text_of(dom, "state")))
        check('class="card state %s"' % state in dom, "the state box has the state's colour class")
        for angle in ("flexion", "pronation"):
            value = text_of(dom, angle)
            check(value is not None and re.fullmatch(r"-?\d+\.\d", value) is not None,
                  "the page shows %s as a number (%r)" % (angle, value))
        quality = text_of(dom, "quality")
        check(quality is not None and re.fullmatch(r"\d+ %", quality) is not None, "the page shows the quality (%r)" % quality)
        check(text_of(dom, "link") == "live", "the page's event stream is connected (%r)" % text_of(dom, "link"))
        t = text_of(dom, "t")
        check(t is not None and re.fullmatch(r"\d+\.\d\d", t) is not None and float(t) > 1.0,
              "the page shows the rows' time (%r)" % t)
        check('id="rezero-box" class="card" hidden' in dom, "no re-zero button without a token in the config")
    finally:
        code, err = d.stop()
    check(code == 0, "elbowd exits 0 (%d)" % code)

    # With a token in the config the page shows the re-zero button; the token typed into it re-zeroes.
    token = "page-test-token-42"
    d = Elbowd(args.elbowd, [], config_text='[output]\nhttp = "127.0.0.1:@PORT@"\nhttp_token = "%s"\nraw_log = false\n' % token)
    try:
        with tempfile.TemporaryDirectory(prefix="elbowd-chromium-") as profile:
            browser = Chromium(chromium, "http://127.0.0.1:%d/" % d.port, profile)
            try:
                deadline = time.monotonic() + 30
                while time.monotonic() < deadline and browser.evaluate(
                        "document.getElementById('rezero-box') ? document.getElementById('rezero-box').hidden : true"):
                    time.sleep(0.25)
                check(browser.evaluate("document.getElementById('rezero-box').hidden") is False,
                      "with http_token configured the page shows the re-zero button")
                browser.evaluate("document.getElementById('token').value = 'not-the-token-0'; "
                                 "document.querySelector('#rezero-form button').click()")
                result = ""
                deadline = time.monotonic() + 10
                while time.monotonic() < deadline and not result.startswith("refused"):
                    result = browser.evaluate("document.getElementById('rezero-result').textContent") or ""
                    time.sleep(0.2)
                check(result.startswith("refused") and d.status()["zero_pose"]["rezeros"] == 0,
                      "a wrong token is refused on the page (%r)" % result)
                browser.evaluate("document.getElementById('token').value = '%s'; "
                                 "document.querySelector('#rezero-form button').click()" % token)
                # Both: the tick counts the re-zero, and the page has the answer (the tick may be first).
                deadline = time.monotonic() + 10
                result = ""
                while time.monotonic() < deadline and not (d.status()["zero_pose"]["rezeros"] == 1 and
                                                           result.startswith("re-zero requested")):
                    time.sleep(0.2)
                    result = browser.evaluate("document.getElementById('rezero-result').textContent") or ""
                check(d.status()["zero_pose"]["rezeros"] == 1 and result.startswith("re-zero requested"),
                      "the page's re-zero button with the token re-zeroes (%r)" % result)
            finally:
                browser.close()
    finally:
        code, err = d.stop()
    check(code == 0, "elbowd exits 0 (%d)" % code)
    print("live view page: %d checks failed" % len(failures) if failures else "live view page: all checks passed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
