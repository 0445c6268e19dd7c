"""Helpers for the live-view tests: start elbowd --simulate with the HTTP server, talk to it."""
import http.client
import json
import os
import signal
import socket
import subprocess
import tempfile
import time


def free_port():
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Elbowd:
    """elbowd --simulate serving on 127.0.0.1:port; stderr goes to a file, read at the end."""

    def __init__(self, elbowd, args, config_text=None):
        self.port = free_port()
        self.tmp = tempfile.TemporaryDirectory(prefix="elbowd-live-")
        cmd = [elbowd, "--simulate", "--no-realtime", "--stdout", "none", "--no-raw-log"]
        if config_text is not None:
            path = os.path.join(self.tmp.name, "elbowd.toml")
            with open(path, "w") as f:
                f.write(config_text.replace("@PORT@", str(self.port)))
            cmd += ["--config", path]
        else:
            cmd += ["--http", "127.0.0.1:%d" % self.port]
        cmd += args
        self.stderr_path = os.path.join(self.tmp.name, "stderr.txt")
        self.stderr = open(self.stderr_path, "w")
        self.proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=self.stderr)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError("elbowd exited early (%d): %s" % (self.proc.returncode, self.read_stderr()))
            try:
                with socket.create_connection(("127.0.0.1", self.port), timeout=1):
                    return
            except OSError:
                time.sleep(0.1)
        raise RuntimeError("elbowd did not listen on port %d within 20 s" % self.port)

    def read_stderr(self):
        self.stderr.flush()
        with open(self.stderr_path) as f:
            return f.read()

    def request(self, method, path, headers=None, body=None, timeout=10):
        conn = http.client.HTTPConnection("127.0.0.1", self.port, timeout=timeout)
        conn.request(method, path, body=body, headers=headers or {})
        r = conn.getresponse()
        data = r.read()
        conn.close()
        return r.status, dict(r.getheaders()), data

    def status(self):
        code, _, body = self.request("GET", "/status")
        assert code == 200, (code, body)
        return json.loads(body)

    def stop(self):
        """SIGTERM; returns (exit code, stderr)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            code = self.proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            code = self.proc.wait()
        err = self.read_stderr()
        self.stderr.close()
        self.tmp.cleanup()
        return code, err


class EventReader:
    """A raw-socket /events client (so the test controls reading and the receive buffer)."""

    def __init__(self, port, query="", rcvbuf=None):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        if rcvbuf is not None:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
        self.sock.settimeout(5)
        self.sock.connect(("127.0.0.1", port))
        self.sock.sendall(("GET /events%s HTTP/1.1\r\nHost: 127.0.0.1\r\nAccept: text/event-stream\r\n\r\n" % query)
                          .encode())
        self.buf = b""
        while b"\r\n\r\n" not in self.buf:
            chunk = self.sock.recv(4096)
            if not chunk:
                break
            self.buf += chunk
        head, _, self.buf = self.buf.partition(b"\r\n\r\n")
        lines = head.decode("latin-1").split("\r\n")
        self.status_code = int(lines[0].split()[1])
        self.headers = {k.strip().lower(): v.strip() for k, v in (l.split(":", 1) for l in lines[1:] if ":" in l)}
        self.chunked = self.headers.get("transfer-encoding", "").lower() == "chunked"
        self.raw = b""      # body bytes (chunked framing removed)
        self.pending = b""  # undecoded chunked bytes
        self.feed(self.buf)

    def feed(self, data):
        if not self.chunked:
            self.raw += data
            return
        self.pending += data
        while True:
            line_end = self.pending.find(b"\r\n")
            if line_end < 0:
                return
            size = int(self.pending[:line_end].split(b";")[0], 16)
            if len(self.pending) < line_end + 2 + size + 2:
                return
            self.raw += self.pending[line_end + 2:line_end + 2 + size]
            self.pending = self.pending[line_end + 2 + size + 2:]

    def read_for(self, seconds):
        """Reads for `seconds`; returns the parsed events [(type, data), ...] completed meanwhile."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.sock.settimeout(max(0.05, end - time.monotonic()))
            try:
                chunk = self.sock.recv(65536)
            except socket.timeout:
                break
            if not chunk:
                break
            self.feed(chunk)
        return self.take_events()

    def take_events(self):
        events = []
        while b"\n\n" in self.raw:
            block, _, self.raw = self.raw.partition(b"\n\n")
            kind, data = "message", []
            for line in block.decode("utf-8").split("\n"):
                if line.startswith("event:"):
                    kind = line[6:].strip()
                elif line.startswith("data:"):
                    data.append(line[5:].lstrip())
            if data:
                events.append((kind, "\n".join(data)))
        return events

    def close(self):
        self.sock.close()
