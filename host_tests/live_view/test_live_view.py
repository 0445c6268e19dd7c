#!/usr/bin/env python3
"""Live view end to end (docs/live-view.md): elbowd --simulate --http on loopback.

  test_live_view.py --elbowd PATH

Checks /, /status, /events (about 100 events/s, each a JSON row with the output CSV's columns,
?rate=), bad requests (4xx, the tick undisturbed), the client limit (503), a client that stops
reading (its rows are dropped and counted; the tick's rings lose nothing), the re-zero token, and
that --http refuses a non-loopback address. Exit 0 = pass, 1 = fail.
"""
import argparse
import json
import socket
import subprocess
import sys
import time

sys.path.insert(0, __import__("os").path.dirname(__file__))
from live_view_common import Elbowd, EventReader  # noqa: E402

failures = []


def check(cond, what):
    print(("ok   " if cond else "FAIL ") + what)
    if not cond:
        failures.append(what)


def raw_request(port, data, wait_s=3.0):
    """Sends raw bytes; returns the status code of the answer (None: closed or silent)."""
    s = socket.create_connection(("127.0.0.1", port), timeout=wait_s)
    s.sendall(data)
    out = b""
    try:
        while b"\r\n" not in out:
            chunk = s.recv(4096)
            if not chunk:
                break
            out += chunk
    except socket.timeout:
        pass
    s.close()
    if not out.startswith(b"HTTP/1."):
        return None
    return int(out.split()[1])


def csv_columns(elbowd):
    """The output CSV's header, from elbowd itself."""
    r = subprocess.run([elbowd, "--simulate", "--no-realtime", "--no-raw-log", "--stdout", "csv", "--duration", "0.2",
                        "--quiet"], capture_output=True, text=True, timeout=60)
    return r.stdout.splitlines()[0].split(",")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--elbowd", required=True)
    args = ap.parse_args()
    columns = csv_columns(args.elbowd)
    check(len(columns) > 10 and "flexion_deg" in columns, "the output CSV header has the columns (%d)" % len(columns))

    # --http takes loopback only; another address must be written in the config.
    r = subprocess.run([args.elbowd, "--simulate", "--http", "0.0.0.0:8080", "--duration", "1"],
                       capture_output=True, text=True, timeout=30)
    check(r.returncode == 2 and "config" in r.stderr and "loopback" in r.stderr,
          "--http 0.0.0.0:PORT is refused with exit 2 naming the config (%d: %s)" % (r.returncode, r.stderr[:120]))

    d = Elbowd(args.elbowd, [])
    try:
        code, headers, body = d.request("GET", "/")
        check(code == 200 and headers.get("Content-Type", "").startswith("text/html") and b"<canvas" in body,
              "GET / is the page (%d, %s)" % (code, headers.get("Content-Type")))
        for asset in (b'src="app.js"', b'href="style.css"'):
            check(asset in body, "the page loads %s from elbowd" % asset.decode())
        check(b"http://" not in body and b"https://" not in body, "the page names no other host (offline)")
        for path in ("/app.js", "/style.css"):
            code, headers, _ = d.request("GET", path)
            check(code == 200, "GET %s 200 (%s)" % (path, headers.get("Content-Type")))

        time.sleep(1.0)
        st = d.status()
        for key in ("state", "quality", "zero_pose", "axes", "range_of_motion", "drops", "clients"):
            check(key in st, "/status has %s" % key)
        check(st["state"] in ("zeroing", "calibrating", "tracking"), "/status state is a tracker state (%s)" % st["state"])
        check(st["rows"] > 50 and st["zero_pose"]["taken"], "/status: rows so far (%d), the zero pose taken" % st["rows"])

        # /events at the full rate: about 100 rows a second, each a JSON row with the CSV's columns.
        ev = EventReader(d.port)
        check(ev.status_code == 200 and ev.headers.get("content-type", "").startswith("text/event-stream"),
              "/events is text/event-stream (%d %s)" % (ev.status_code, ev.headers.get("content-type")))
        ev.read_for(0.5)
        t0 = time.monotonic()
        events = ev.read_for(4.0)
        elapsed = time.monotonic() - t0
        rows = [json.loads(data) for kind, data in events if kind == "message"]
        rate = len(rows) / elapsed
        check(80 <= rate <= 120, "/events gives about 100 rows/s (%.1f rows/s over %.1f s)" % (rate, elapsed))
        check(all(list(r.keys()) == columns for r in rows), "every event is a JSON row with the CSV's column names")
        ts = [r["t"] for r in rows]
        check(all(b > a for a, b in zip(ts, ts[1:])), "event t strictly increases (none repeated)")
        steps = [round((b - a) * 100) for a, b in zip(ts, ts[1:])]
        check(steps and max(steps) <= 2, "no gaps in a reading client's rows (largest step %s ticks)" % (max(steps) if steps else None))
        ev.close()

        slow = EventReader(d.port, "?rate=10")
        events = slow.read_for(3.0)
        n = sum(1 for k, _ in events if k == "message")
        check(20 <= n <= 40, "?rate=10 gives about 10 rows/s (%d in 3 s)" % n)
        slow.close()

        # Bad requests: the right 4xx, and the tick goes on.
        code, _, _ = d.request("GET", "/no-such-page")
        check(code == 404, "unknown path 404 (%d)" % code)
        code, headers, _ = d.request("PUT", "/status")
        check(code == 405 and "GET" in headers.get("Allow", ""), "PUT /status 405 with Allow (%d)" % code)
        code, _, _ = d.request("GET", "/rezero")
        check(code == 405, "GET /rezero 405 (%d)" % code)
        code, _, _ = d.request("POST", "/events")
        check(code == 405, "POST /events 405 (%d)" % code)
        code, _, _ = d.request("GET", "/events?rate=fast")
        check(code == 400, "/events?rate=fast 400 (%d)" % code)
        code, _, body = d.request("POST", "/rezero")
        check(code == 403 and b"disabled" in body, "POST /rezero without a configured token: 403, disabled (%d)" % code)
        code = raw_request(d.port, b"GET / HTTP/1.1\r\nHost: x\r\nX-Long: " + b"a" * 20000 + b"\r\n\r\n")
        check(code == 431, "a 20 kB header 431 (%s)" % code)
        code = raw_request(d.port, b"GET /" + b"a" * 20000 + b" HTTP/1.1\r\nHost: x\r\n\r\n")
        check(code == 414, "a 20 kB URL 414 (%s)" % code)
        code = raw_request(d.port, b"\x01\x02 garbage\xff HTTP/1.1\r\n\r\n")
        check(code == 400, "garbage bytes 400 (%s)" % code)
        code = raw_request(d.port, b"\xff\xfe\xfd garbage \x80\x81\r\n\r\n")
        check(code == 400, "more garbage bytes 400 (%s)" % code)
        code = raw_request(d.port, b"GET / HTTP/1.1\r\nHost: x\r\nBad Header Line\r\n\r\n")
        check(code == 400, "a header line without a colon 400 (%s)" % code)
        code = raw_request(d.port, b"\x16\x03\x01\x02\x00\x01\x00\x01\xfc\x03\x03" + bytes(range(1, 256)), 2.0)
        check(code is None, "a TLS hello is closed without an answer (%s)" % code)
        code, _, _ = d.request("GET", "/status")
        check(code == 200, "still serving after the bad requests (%d)" % code)

        # The client limit (4 by default): the 5th stream gets 503, politely; closing one frees a place.
        deadline = time.monotonic() + 2  # the closed streams above free their places
        while time.monotonic() < deadline and d.status()["clients"]["connected"] != 0:
            time.sleep(0.05)
        check(d.status()["clients"]["connected"] == 0, "closed streams free their places within 2 s")
        streams = [EventReader(d.port) for _ in range(4)]
        check(all(s.status_code == 200 for s in streams),
              "4 streams at once accepted (%s)" % [s.status_code for s in streams])
        fifth = EventReader(d.port)
        check(fifth.status_code == 503 and fifth.headers.get("retry-after") == "10",
              "the 5th stream 503 with Retry-After (%d)" % fifth.status_code)
        fifth.close()
        check(d.status()["clients"]["connected"] == 4, "/status counts 4 connected streams")
        for s in streams:
            s.close()
        time.sleep(0.5)
        again = EventReader(d.port)
        check(again.status_code == 200, "after closing them a stream is accepted again (%d)" % again.status_code)
        again.close()

        # A client that stops reading: its rows are dropped and counted, nothing else loses a row.
        before = d.status()
        stalled = EventReader(d.port, rcvbuf=4096)
        reader = EventReader(d.port)
        stall_s = 8.0
        got = reader.read_for(stall_s)  # `stalled` reads nothing meanwhile
        read_rows = sum(1 for k, _ in got if k == "message")
        st = d.status()
        streams = st["clients"]["streams"]
        dropped = sorted(s["dropped_rows"] for s in streams)
        check(len(streams) == 2 and dropped[0] == 0 and dropped[1] > 100,
              "the stalled client's rows are dropped and counted (%s), the reading one's are not" % dropped)
        check(st["drops"]["clients"] >= dropped[1], "/status drops.clients counts them (%d)" % st["drops"]["clients"])
        check(read_rows >= 0.8 * 100 * stall_s, "the reading client got its rows meanwhile (%d in %.0f s)" % (read_rows, stall_s))
        rom = st["range_of_motion"]
        check(rom["flexion_rows"] > 0 and rom["flexion_min_deg"] <= rom["flexion_p5_deg"] <= rom["flexion_p95_deg"]
              <= rom["flexion_max_deg"] and rom["flexion_rows"] <= st["rows"],
              "/status range_of_motion: flexion %.1f .. %.1f deg over %d rows" % (
                  rom["flexion_min_deg"], rom["flexion_max_deg"], rom["flexion_rows"]))
        for key in ("output_ring", "acquisition_ring", "http_ring"):
            check(st["drops"][key] == before["drops"][key] == 0, "no %s drops while a client stalls (%d)" % (key, st["drops"][key]))
        outputs = st["counters"]["outputs"] - before["counters"]["outputs"]
        check(outputs >= 0.8 * 100 * stall_s, "the tick ran meanwhile (%d outputs)" % outputs)
        print("note: missed ticks so far %d (host load; no HTTP work is on the tick's path)" % st["drops"]["missed_ticks"])
        # Once it reads again it gets rows, and a 'drops' event telling how many it lost.
        stalled.sock.settimeout(5)
        events = stalled.read_for(3.0)
        drops_events = [json.loads(data) for k, data in events if k == "drops"]
        check(any(e["dropped_rows"] > 0 for e in drops_events), "the stalled client is told of its drops (%s)" % drops_events[-1:])
        stalled.close()
        reader.close()
    finally:
        code, err = d.stop()
    check(code == 0, "elbowd exits 0 on SIGTERM (%d)" % code)
    summary = [l for l in err.splitlines() if l.startswith("elbowd: http:")]
    check(bool(summary) and "rows dropped for slow clients" in summary[-1], "the exit summary has the HTTP line")
    if summary:
        n = int(summary[-1].split("rows dropped for slow clients ")[1].split(",")[0])
        check(n > 100, "the summary counts the dropped rows (%d)" % n)
    check("ring drops acquisition 0 output 0" in err, "the summary shows no ring drops")

    # The re-zero token and the client limit from the config.
    token = "test-token-0123456789"
    cfg = '[output]\nhttp = "127.0.0.1:@PORT@"\nhttp_token = "%s"\nhttp_max_clients = 1\nraw_log = false\n' % token
    d = Elbowd(args.elbowd, [], config_text=cfg)
    try:
        one = EventReader(d.port)
        two = EventReader(d.port)
        check(one.status_code == 200 and two.status_code == 503, "http_max_clients = 1: the 2nd stream 503")
        one.close()
        two.close()
        code, _, _ = d.request("POST", "/rezero")
        check(code == 403, "POST /rezero without the token 403 (%d)" % code)
        code, _, _ = d.request("POST", "/rezero", {"Authorization": "Bearer wrong-token-0123456789"})
        check(code == 403, "POST /rezero with a wrong token 403 (%d)" % code)
        check(d.status()["zero_pose"]["rezeros"] == 0, "no re-zero after refused requests")
        code, _, body = d.request("POST", "/rezero", {"Authorization": "Bearer " + token}, body=b"x=1")
        check(code == 202, "POST /rezero with the token 202 (%d %s)" % (code, body))
        deadline = time.monotonic() + 3
        while time.monotonic() < deadline and d.status()["zero_pose"]["rezeros"] != 1:
            time.sleep(0.1)
        st = d.status()
        check(st["zero_pose"]["rezeros"] == 1 and st["rezero"]["requested"] == 1,
              "the token's re-zero reached the tick (rezeros %d)" % st["zero_pose"]["rezeros"])
        stalled = EventReader(d.port, rcvbuf=4096)  # connected and not reading when elbowd stops
        time.sleep(3)
    finally:
        t0 = time.monotonic()
        code, err = d.stop()
        stop_s = time.monotonic() - t0
    check(stop_s < 5, "SIGTERM with a stalled client connected: elbowd exits in %.2f s" % stop_s)
    check(code == 0 and "http: re-zero requested by 127.0.0.1" in err, "re-zero said on stderr, exit 0")

    print("live view: %d checks failed" % len(failures) if failures else "live view: all checks passed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
