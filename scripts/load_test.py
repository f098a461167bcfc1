#!/usr/bin/env python3
"""Load test of `bodyshape serve` on loopback, bounded in count and time.

1. At the defaults: CLIENTS concurrent clients post the demo's photos (plates and
   camera file) to /v1/estimate until REQUESTS estimates are done; every answer must
   be 200 (none lost or failed). Prints p50/p99 latency, throughput and the server's
   peak memory (VmHWM).
2. With --workers 2 --queue 2: max(CLIENTS, 8) clients at once, so the ones past
   the four admitted get 429 with Retry-After; the server must stay up and answer
   /healthz.

Usage: scripts/load_test.py [--clients 16] [--requests 200] [--binary PATH] [--json]
(CI runs --clients 4 --requests 20). Exits 1 when a point fails.
"""

import argparse
import http.client
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time

BOUNDARY = "bodyshape-load-test-boundary"


def multipart(fields):
    body = bytearray()
    for name, data in fields:
        body += f'--{BOUNDARY}\r\nContent-Disposition: form-data; name="{name}"; filename="{name}"\r\n\r\n'.encode()
        body += data + b"\r\n"
    body += f"--{BOUNDARY}--\r\n".encode()
    return bytes(body)


def start_server(binary, args):
    proc = subprocess.Popen(
        [binary, "serve", "--addr", "127.0.0.1:0", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    line = proc.stdout.readline().strip()
    prefix = "listening on http://"
    if not line.startswith(prefix):
        proc.kill()
        sys.exit(f"the server did not start: {line!r}")
    host, port = line[len(prefix):].rsplit(":", 1)
    return proc, host, int(port)


def post(host, port, body, timeout=120):
    conn = http.client.HTTPConnection(host, port, timeout=timeout)
    started = time.monotonic()
    try:
        conn.request("POST", "/v1/estimate", body, {"Content-Type": f"multipart/form-data; boundary={BOUNDARY}"})
        r = conn.getresponse()
        r.read()
        return r.status, time.monotonic() - started, r.getheader("Retry-After")
    except OSError as e:
        return f"error: {e}", time.monotonic() - started, None
    finally:
        conn.close()


def healthy(host, port):
    try:
        conn = http.client.HTTPConnection(host, port, timeout=10)
        conn.request("GET", "/healthz")
        ok = conn.getresponse().status == 200
        conn.close()
        return ok
    except OSError:
        return False


def peak_memory_mb(pid):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def quantile(xs, q):
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(round(q * (len(xs) - 1))))]


def run_load(binary, body, clients, requests):
    proc, host, port = start_server(binary, [])
    results, lock, next_index = [], threading.Lock(), [0]

    def client():
        while True:
            with lock:
                if next_index[0] >= requests:
                    return
                next_index[0] += 1
            answer = post(host, port, body)
            with lock:
                results.append(answer)

    started = time.monotonic()
    threads = [threading.Thread(target=client) for _ in range(clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    wall = time.monotonic() - started
    memory = peak_memory_mb(proc.pid)
    proc.terminate()
    proc.wait(timeout=30)
    latencies = [r[1] for r in results if r[0] == 200]
    failed = [r[0] for r in results if r[0] != 200]
    return {
        "clients": clients,
        "requests": requests,
        "ok": len(latencies),
        "failed": len(failed),
        "failures": sorted({str(f) for f in failed}),
        "p50_s": statistics.median(latencies) if latencies else None,
        "p99_s": quantile(latencies, 0.99) if latencies else None,
        "throughput_per_s": len(latencies) / wall,
        "wall_s": wall,
        "peak_memory_mb": memory,
    }


def run_overload(binary, body, clients):
    proc, host, port = start_server(binary, ["--workers", "2", "--queue", "2"])
    results, lock = [], threading.Lock()

    def client():
        answer = post(host, port, body)
        with lock:
            results.append(answer)

    threads = [threading.Thread(target=client) for _ in range(clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    up = healthy(host, port)
    proc.terminate()
    proc.wait(timeout=30)
    statuses = [r[0] for r in results]
    return {
        "clients": clients,
        "ok": statuses.count(200),
        "refused_429": statuses.count(429),
        "retry_after_given": all(r[2] for r in results if r[0] == 429),
        "other": sorted({str(s) for s in statuses if s not in (200, 429)}),
        "server_up_after": up,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--clients", type=int, default=16)
    ap.add_argument("--requests", type=int, default=200)
    ap.add_argument("--binary", default="target/release/bodyshape")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if not os.path.exists(args.binary):
        sys.exit(f"{args.binary}: no such binary (cargo build --release first)")
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([args.binary, "demo", "--out", tmp], check=True, stdout=subprocess.DEVNULL)
        read = lambda n: open(os.path.join(tmp, n), "rb").read()
        body = multipart([
            ("front", read("photo_front.png")), ("front_bg", read("plate_front.png")),
            ("side", read("photo_side.png")), ("side_bg", read("plate_side.png")),
            ("cameras", read("cameras.json")),
        ])
    load = run_load(args.binary, body, args.clients, args.requests)
    overload = run_overload(args.binary, body, max(args.clients, 8))
    report = {"cores": os.cpu_count(), "load": load, "overload_workers_2_queue_2": overload}
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(f"{load['clients']} clients, {load['requests']} estimates on {os.cpu_count()} cores: "
              f"{load['ok']} ok, {load['failed']} failed; p50 {load['p50_s']:.2f} s, p99 {load['p99_s']:.2f} s, "
              f"{load['throughput_per_s']:.2f} estimates/s, peak memory {load['peak_memory_mb']:.0f} MB")
        print(f"--queue 2, {overload['clients']} at once: {overload['ok']} ok, {overload['refused_429']} refused "
              f"(429), server up after: {overload['server_up_after']}")
    ok = (load["failed"] == 0 and load["ok"] == args.requests and load["peak_memory_mb"] < 1536
          and overload["refused_429"] > 0 and overload["retry_after_given"] and not overload["other"]
          and overload["server_up_after"])
    if not ok:
        print("LOAD TEST FAILED", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
