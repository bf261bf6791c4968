"""The README's peer table: estim's criterion medians next to FilterPy's, from one run.

Usage: `python table.py CRITERION_DIR FILTERPY_JSON` (run.sh calls it). Reads each
bench's `new/estimates.json` (criterion's median, ns) and the FilterPy timings printed
by `filterpy_ins15.py`, and prints a Markdown table: both medians, the ratio, and the
achieved GFLOP/s against the dense flop count of the operation (N = 15 states, m
measurement rows: the covariance step `F P F^T + Q` is 4N^3 flops, a Kalman update
`HP, S = HPH^T + R, K = P H^T S^-1, P - K HP` about 4mN^2 + 4m^2 N). estim's structured
paths do fewer flops than the dense count: their figure is the dense-equivalent rate.
A line above the table names the machine and the commit measured; a row below it sets
the OpenShoe log's per-sample time against OpenShoe's C implementation (the project's
anchor figure, `OPENSHOE_C_US`, measured once on this project's machine, not in this
run).
"""

import json
import os
import subprocess
import sys

N = 15

ROWS = [
    # (label, criterion id, FilterPy key, flops or None)
    ("EKF predict (one IMU sample)", "ins15/predict", "predict", 4 * N**3),
    ("ZUPT update (3-D)", "ins15/zupt_update", "zupt_update", 4 * 3 * N**2 + 4 * 9 * N),
    ("heading update (1-D)", "ins15/heading_update", "heading_update", 4 * N**2 + 4 * N),
    ("UKF predict + ZUPT", "ukf/ins15_step", "ukf_step", None),
    ("iterated EKF ZUPT", "iekf/ins15_zupt_update", None, None),
    ("dense generic predict", "dense/ins15_predict", None, 4 * N**3),
    ("mechanization alone (the state part of one predict)", "ins15_parts/mechanization", None, None),
]

# OpenShoe's C implementation (SHOE + 9-state ZUPT EKF, gcc -O2) on its own walks,
# microseconds per IMU sample: the project's anchor (DESIGN.md, section 8).
OPENSHOE_C_US = (1.9, 2.7)


def machine():
    """The CPU's model name and vector extensions (Linux), or what Python knows."""
    import platform

    model, flags = None, None
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                key, _, value = line.partition(":")
                key = key.strip()
                if key == "model name" and model is None:
                    model = value.strip()
                elif key == "flags" and flags is None:
                    flags = set(value.split())
    except OSError:
        pass
    model = model or platform.processor() or platform.machine()
    if flags is None:
        return f"{model}, {os.cpu_count()} logical cores"
    avx2 = "yes" if {"avx2", "fma"} <= flags else "no"
    avx512 = "yes" if "avx512f" in flags else "no"
    return f"{model}, {os.cpu_count()} logical cores (AVX2+FMA {avx2}, AVX-512F {avx512})"


def commit():
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True, text=True)
        return out.stdout.strip() + (" with local changes" if dirty.stdout.strip() else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown commit"


def median_ns(root, bench_id):
    path = os.path.join(root, *bench_id.split("/"), "new", "estimates.json")
    try:
        with open(path) as f:
            return json.load(f)["median"]["point_estimate"]
    except (OSError, KeyError, ValueError):
        return None


def throughput(root, bench_id):
    """The samples per iteration (criterion's `Throughput::Elements`), or None."""
    path = os.path.join(root, *bench_id.split("/"), "new", "benchmark.json")
    try:
        with open(path) as f:
            return json.load(f)["throughput"]["Elements"]
    except (OSError, KeyError, TypeError, ValueError):
        return None


def fmt_time(ns):
    if ns is None:
        return "—"
    if ns < 1e3:
        return f"{ns:.0f} ns"
    if ns < 1e6:
        return f"{ns / 1e3:.2f} µs"
    return f"{ns / 1e6:.2f} ms"


def main():
    root, peer_path = sys.argv[1], sys.argv[2]
    with open(peer_path) as f:
        peer = json.load(f)
    meta = peer["meta"]
    print(f"Machine: {machine()}; estim at {commit()}.")
    print()
    print(
        f"| operation | estim (criterion median) | FilterPy {meta['filterpy']} "
        f"(NumPy {meta['numpy']}, Python {meta['python']}) | FilterPy / estim | "
        "estim GFLOP/s (dense-equivalent) |"
    )
    print("| --- | --- | --- | --- | --- |")
    for label, bench_id, key, flops in ROWS:
        ours = median_ns(root, bench_id)
        theirs = peer["seconds"].get(key) * 1e9 if key else None
        ratio = f"{theirs / ours:.0f}×" if ours and theirs else "—"
        gflops = f"{flops / ours:.1f}" if ours and flops else "—"
        print(f"| {label} (`{bench_id}`) | {fmt_time(ours)} | {fmt_time(theirs)} | {ratio} | {gflops} |")
    for bench_id in (
        "pipeline/paper_trial",
        "pipeline/openshoe",
        "pipeline/paper_trial_stream",
        "pipeline/openshoe_stream",
    ):
        ns = median_ns(root, bench_id)
        samples = throughput(root, bench_id)
        rate = f"{samples / ns * 1e9 / 1e3:.0f} k samples/s, " if ns and samples else ""
        per = f"{ns / samples * 1e-3:.2f} µs/sample" if ns and samples else "—"
        print(f"| whole navigator, `{bench_id}` | {fmt_time(ns)} per run ({rate}{per}) | — | — | — |")
    ns, samples = median_ns(root, "pipeline/openshoe"), throughput(root, "pipeline/openshoe")
    if ns and samples:
        ours_us = ns / samples * 1e-3
        lo, hi = OPENSHOE_C_US
        print(
            f"| OpenShoe C (-O2), the same walk, per sample (anchor, not this run) | {ours_us:.2f} µs (`pipeline/openshoe`) "
            f"| {lo}–{hi} µs | {lo / ours_us:.1f}–{hi / ours_us:.1f}× | — |"
        )


if __name__ == "__main__":
    main()
