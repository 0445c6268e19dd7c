#!/usr/bin/env python3
"""What the live view's clients cost the tick (docs/firmware-performance.md, "Live view").

  scripts/live_view_load.py --elbowd build/host-release/firmware/elbowd [--duration 60] [--seed 1]
                            [--clients N] [--stall-s S] [--no-realtime] [--no-http]

Runs elbowd --simulate --http 127.0.0.1:PORT for --duration seconds of real time with N clients
reading /events at the full rate (threads of this script) and, with --stall-s, one more client that
connects, reads nothing for S seconds (a 4 KiB receive buffer, so its backlog fills at once), then
reads again. --no-http: no HTTP server at all (the baseline). At the end it prints elbowd's own
latency line (data-ready edge -> output line, p50/p99/max), its missed ticks and ring drops, its CPU
time (user + system, the kernel's rusage of this script's children: elbowd only) and peak RSS, the rows each client got
and the rows dropped for the stalled client. Loopback only; bounded in time.
"""
import argparse
import json
import os
import re
import resource
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "host_tests", "live_view"))
from live_view_common import EventReader, free_port  # noqa: E402


def status(port):
    import http.client
    c = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
    c.request("GET", "/status")
    body = c.getresponse().read()
    c.close()
    return json.loads(body)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--elbowd", required=True)
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--clients", type=int, default=0)
    ap.add_argument("--stall-s", type=float, default=0.0)
    ap.add_argument("--no-realtime", action="store_true")
    ap.add_argument("--no-http", action="store_true")
    args = ap.parse_args()
    if args.clients + (1 if args.stall_s > 0 else 0) > 4:
        ap.error("at most 4 clients in all (elbowd's default http_max_clients)")
    if args.no_http and (args.clients or args.stall_s):
        ap.error("--no-http takes no clients")

    port = free_port()
    tmp = tempfile.mkdtemp(prefix="elbowd-load-")
    cmd = [args.elbowd, "--simulate", "--duration", str(args.duration), "--seed", str(args.seed), "--stdout", "csv",
           "--raw-log", os.path.join(tmp, "raw.csv")]
    if not args.no_http:
        cmd += ["--http", "127.0.0.1:%d" % port]
    if args.no_realtime:
        cmd.append("--no-realtime")
    err_path = os.path.join(tmp, "stderr.txt")
    with open(err_path, "w") as err, open(os.devnull, "w") as out:
        proc = subprocess.Popen(cmd, stdout=out, stderr=err)
    if not args.no_http:
        deadline = time.monotonic() + 10
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                if time.monotonic() > deadline or proc.poll() is not None:
                    sys.exit("elbowd did not start: " + open(err_path).read())
                time.sleep(0.05)

    stop = threading.Event()
    received = [0] * args.clients

    def reader(i):
        ev = EventReader(port)
        while not stop.is_set():
            received[i] += sum(1 for k, _ in ev.read_for(0.5) if k == "message")
        ev.close()

    threads = [threading.Thread(target=reader, args=(i,), daemon=True) for i in range(args.clients)]
    for t in threads:
        t.start()
    stalled_dropped = None
    stalled_rows = 0
    if args.stall_s > 0:
        time.sleep(2.0)
        stalled = EventReader(port, rcvbuf=4096)
        time.sleep(args.stall_s)
        st = status(port)
        stalled_dropped = max(s["dropped_rows"] for s in st["clients"]["streams"])
        stalled_rows = sum(1 for k, _ in stalled.read_for(3.0) if k == "message")
        stalled.close()
    final_status = None
    if not args.no_http:
        while proc.poll() is None:
            try:
                final_status = status(port)
            except (OSError, ValueError):
                break
            time.sleep(0.5)
    stop.set()
    code = proc.wait()
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)  # elbowd is this script's only child
    err_text = open(err_path).read()
    lat = re.search(r"p50 ([\d.]+) p99 ([\d.]+) max ([\d.]+) \(n = (\d+)\)", err_text)
    ticks = re.search(r"ticks (\d+), missed (\d+) \(processed late (\d+)\), outputs (\d+)", err_text)
    drops = re.search(r"ring drops acquisition (\d+) output (\d+)", err_text)
    http_line = [l for l in err_text.splitlines() if l.startswith("elbowd: http:")]
    cpu_s = usage.ru_utime + usage.ru_stime
    result = {
        "command": " ".join(cmd),
        "clients_reading": args.clients,
        "stall_s": args.stall_s,
        "exit": code,
        "latency_ms": {"p50": float(lat.group(1)), "p99": float(lat.group(2)), "max": float(lat.group(3)),
                       "n": int(lat.group(4))} if lat else None,
        "ticks": int(ticks.group(1)) if ticks else None,
        "missed_ticks": int(ticks.group(2)) if ticks else None,
        "outputs": int(ticks.group(4)) if ticks else None,
        "ring_drops_acquisition_output": [int(drops.group(1)), int(drops.group(2))] if drops else None,
        "cpu_s": round(cpu_s, 3),
        "cpu_percent_of_one_core": round(100.0 * cpu_s / args.duration, 2),
        "max_rss_mb": round(usage.ru_maxrss / 1024.0, 1),
        "rows_per_reading_client": received,
        "stalled_client_dropped_rows": stalled_dropped,
        "stalled_client_rows_after": stalled_rows if args.stall_s > 0 else None,
        "http_summary": http_line[-1] if http_line else None,
        "loadavg": os.getloadavg(),
    }
    print(json.dumps(result, indent=1))
    return 0 if result["exit"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
