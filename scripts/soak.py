#!/usr/bin/env python3
"""Soak of the live loop (issue #27, docs/reliability.md): binocle-avoid live in closed loop with the
simulator for SECONDS, its resident memory and open file descriptors sampled every second.

Passes when, after the warm-up, RSS grows by less than --max-growth (fraction, between the mean of
the first and of the last minute-long window) and the descriptor count does not grow; no safety
record other than the final 'ended' (no stale pair, stage or device error); exit code 0. Prints one
JSON summary on stdout (RSS, fds, latency p50/p99/max, frames, events) and exits 1 on a failure.

Usage: scripts/soak.py [--bin build/bin] [--scene data/scenes/avoid_right_obstacle.yaml] [--seconds 600]
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time


def rss_kib(pid):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return None


def fd_count(pid):
    return len(os.listdir(f"/proc/{pid}/fd"))


def percentile(sorted_values, q):
    if not sorted_values:
        return None
    return sorted_values[min(len(sorted_values) - 1, int(round(q * (len(sorted_values) - 1))))]


def main():
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bin", default=os.path.join(root, "build", "bin"))
    ap.add_argument("--scene", default=os.path.join(root, "data", "scenes", "avoid_right_obstacle.yaml"))
    ap.add_argument("--seconds", type=float, default=600)
    ap.add_argument("--warmup", type=float, default=None, help="s before the first window (default: 10%% of the run)")
    ap.add_argument("--window", type=float, default=None, help="s per compared window (default: min(60, 20%% of the run))")
    ap.add_argument("--max-growth", type=float, default=0.01)
    ap.add_argument("--supersample", type=int, default=1)
    ap.add_argument("--samples", help="also write the samples (t_s,rss_kib,fds) as CSV here")
    a = ap.parse_args()
    warmup = a.warmup if a.warmup is not None else 0.1 * a.seconds
    window = a.window if a.window is not None else min(60.0, 0.2 * a.seconds)

    with tempfile.TemporaryDirectory() as work:
        out = os.path.join(work, "live.jsonl")
        cmd = [os.path.join(a.bin, "binocle-avoid"), "live", "--left", "sim:" + a.scene, "--max-seconds",
               str(a.seconds), "--supersample", str(a.supersample), "-o", out]
        start = time.monotonic()
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        samples = []  # (seconds since start, RSS KiB, fds)
        while proc.poll() is None:
            try:
                samples.append((time.monotonic() - start, rss_kib(proc.pid), fd_count(proc.pid)))
            except (FileNotFoundError, ProcessLookupError):
                break
            time.sleep(1.0)
        err = proc.stderr.read().decode(errors="replace")
        rc = proc.wait()
        records = []
        if os.path.exists(out):
            with open(out) as f:
                records = [json.loads(line) for line in f if line.strip()]

    samples = [s for s in samples if s[1] is not None]
    end = samples[-1][0] if samples else 0
    first = [s for s in samples if warmup <= s[0] < warmup + window]
    last = [s for s in samples if s[0] >= end - window]
    rss_first = statistics.mean(s[1] for s in first) if first else None
    rss_last = statistics.mean(s[1] for s in last) if last else None
    growth = (rss_last - rss_first) / rss_first if rss_first else None
    fds_after_warmup = [s[2] for s in samples if s[0] >= warmup]
    steady = [s for s in samples if s[0] >= warmup]
    slope = None  # least-squares RSS trend after the warm-up, KiB per minute
    if len(steady) >= 3:
        mt = statistics.mean(s[0] for s in steady)
        mr = statistics.mean(s[1] for s in steady)
        den = sum((s[0] - mt) ** 2 for s in steady)
        slope = 60.0 * sum((s[0] - mt) * (s[1] - mr) for s in steady) / den if den > 0 else None
    if a.samples:
        with open(a.samples, "w") as f:
            f.write("t_s,rss_kib,fds\n")
            f.writelines(f"{t:.1f},{r},{n}\n" for t, r, n in samples)
    latencies = sorted(r["latency_ms"] for r in records if "latency_ms" in r)
    events = {}
    for r in records:
        if "event" in r:
            events[r["event"]] = events.get(r["event"], 0) + 1
    summary = next((r for r in records if r.get("format") == "binocle.live_summary/1"), {})
    unexpected = {k: v for k, v in events.items() if k != "ended"}
    failures = []
    if rc != 0:
        failures.append(f"exit code {rc}: {err.strip().splitlines()[-1] if err.strip() else ''}")
    if growth is None:
        failures.append("too few samples after the warm-up")
    elif growth >= a.max_growth:
        failures.append(f"RSS grew {growth * 100:.2f} % (limit {a.max_growth * 100:.2f} %)")
    if fds_after_warmup and max(fds_after_warmup) > fds_after_warmup[0]:
        failures.append(f"open descriptors grew {fds_after_warmup[0]} -> {max(fds_after_warmup)}")
    if unexpected:
        failures.append(f"safety events {unexpected}")
    result = {
        "scene": os.path.relpath(a.scene, root), "seconds": round(end, 1), "samples": len(samples),
        "warmup_s": warmup, "window_s": window,
        "rss_kib": {"first_window": rss_first, "last_window": rss_last, "max": max((s[1] for s in samples), default=None)},
        "rss_growth_percent": None if growth is None else round(growth * 100, 3),
        "rss_trend_kib_per_min": None if slope is None else round(slope, 1),
        "fds": {"after_warmup": fds_after_warmup[0] if fds_after_warmup else None,
                "max": max(fds_after_warmup, default=None)},
        "frames": summary.get("frames"), "fps": summary.get("fps"), "stops": summary.get("stops"),
        "latency_ms": {"p50": percentile(latencies, 0.5), "p99": percentile(latencies, 0.99),
                       "max": latencies[-1] if latencies else None},
        "events": events, "exit_code": rc, "failures": failures,
    }
    print(json.dumps(result))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
