#!/usr/bin/env python3
"""The live view's page in headless Chromium (docs/live-view.md).

  test_live_view_page.py --elbowd PATH [--screenshot OUT.png]

Starts elbowd --simulate --http on a free loopback port, waits until the simulated wearer is
tracking, loads the page in headless Chromium at a phone's width (360 px) with --dump-dom, and
checks that the rendered DOM shows the live state: the state hint elbowd's /status gives, both
angles as numbers, the quality, and the rows' time. Exit 77 (skip) without chromium.
"""
import argparse
import os
import re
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


def run_chromium(chromium, url, what):
    """--dump-dom (what=None) or --screenshot=what, with a fresh profile; returns stdout."""
    with tempfile.TemporaryDirectory(prefix="elbowd-chromium-") as profile:
        cmd = [chromium] + CHROMIUM_FLAGS + ["--user-data-dir=" + profile, "--timeout=5000"]
        cmd += ["--dump-dom"] if what is None else ["--screenshot=" + what]
        r = subprocess.run(cmd + [url], capture_output=True, text=True, timeout=120)
        if r.returncode != 0:
            raise RuntimeError("chromium failed (%d): %s" % (r.returncode, r.stderr[-500:]))
        return r.stdout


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
        dom = ""
        # The DOM is dumped once the page has loaded; the rows come a moment later on a loaded
        # machine, so a page that shows no row yet is loaded again (at most 3 times).
        for _ in range(3):
            dom = run_chromium(chromium, url, None)
            if (text_of(dom, "flexion") or "—") != "—":
                break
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
        if args.screenshot:
            run_chromium(chromium, url, os.path.abspath(args.screenshot))
            print("screenshot: %s" % args.screenshot)
    finally:
        code, err = d.stop()
    check(code == 0, "elbowd exits 0 (%d)" % code)
    print("live view page: %d checks failed" % len(failures) if failures else "live view page: all checks passed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
