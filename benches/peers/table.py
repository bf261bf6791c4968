"""The README's peer table: estim's criterion medians next to FilterPy's, from one run.

Usage: `python table.py CRITERION_DIR FILTERPY_JSON` (run.sh calls it). Reads each
bench's `new/estimates.json` (criterion's median, ns) and the FilterPy timings printed
by `filterpy_ins15.py`, and prints a Markdown table: both medians, the ratio, and the
achieved GFLOP/s against the dense flop count of the operation (N = 15 states, m
measurement rows: the covariance step `F P F^T + Q` is 4N^3 flops, a Kalman update
`HP, S = HPH^T + R, K = P H^T S^-1, P - K HP` about 4mN^2 + 4m^2 N). estim's structured
paths do fewer flops than the dense count: their figure is the dense-equivalent rate.
"""

import json
import os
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
]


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


if __name__ == "__main__":
    main()
