#!/usr/bin/env python3
"""The peer of bench_conv: the same conv2d / pooling / interpolate cases in PyTorch (oneDNN on the CPU).

Usage:  python3 bench/torch_conv.py [bench_conv.json] [--threads 2] [--filter SUBSTRING] [--json out.json] [--cpu]

Times forward and forward+backward (median after warm-up, like bench_util.hpp) with torch.set_num_threads(N)
(2 by default, as docs/PERFORMANCE.md's peer figures). Given bench_conv's JSON it prints, per case, the ratio
torch_time / gatedrccb_time for the rows with the same name and thread count (> 1: gatedrccb is faster).
Run it right after bench_conv on the same machine; absolute times drift by ±30 % on the shared 2-core box.
--cpu: 1 thread, timed by the thread's CPU clock, to compare with `bench_conv out.json "" --cpu` when the box is
overloaded (wall-clock medians then mostly measure the other processes).
"""
import argparse
import json
import os
import time

import torch
import torch.nn.functional as F

# name, C_in, C_out, H, W, (kh, kw), stride, (ph, pw), groups, input needs grad — identical to bench_conv.cpp.
CONV = [
    ("cre stem 7x7 3-64 s2", 3, 64, 256, 512, (7, 7), 2, (3, 3), 1, False),
    ("cre 3x3 64-64 @1/2", 64, 64, 128, 256, (3, 3), 1, (1, 1), 1, True),
    ("cre 3x3 64-96 s2 @1/2", 64, 96, 128, 256, (3, 3), 2, (1, 1), 1, True),
    ("cre 3x3 96-96 @1/4", 96, 96, 64, 128, (3, 3), 1, (1, 1), 1, True),
    ("cre 3x3 96-128 @1/4", 96, 128, 64, 128, (3, 3), 1, (1, 1), 1, True),
    ("cre 3x3 128-128 @1/4", 128, 128, 64, 128, (3, 3), 1, (1, 1), 1, True),
    ("cre head 1x1 128-256 @1/4", 128, 256, 64, 128, (1, 1), 1, (0, 0), 1, True),
    ("upd convc1 1x1 36-256", 36, 256, 64, 128, (1, 1), 1, (0, 0), 1, True),
    ("upd convc2 3x3 256-192", 256, 192, 64, 128, (3, 3), 1, (1, 1), 1, True),
    ("upd convf1 7x7 2-128", 2, 128, 64, 128, (7, 7), 1, (3, 3), 1, True),
    ("upd gru 1x5 384-128", 384, 128, 64, 128, (1, 5), 1, (0, 2), 1, True),
    ("upd gru 5x1 384-128", 384, 128, 64, 128, (5, 1), 1, (2, 0), 1, True),
    ("mpvit stem 3x3 3-32 s2", 3, 32, 256, 512, (3, 3), 2, (1, 1), 1, False),
    ("mpvit dw 3x3 64 @1/4", 64, 64, 64, 128, (3, 3), 1, (1, 1), 64, True),
    ("mpvit dw 3x3 128 @1/8", 128, 128, 32, 64, (3, 3), 1, (1, 1), 128, True),
    ("mpvit pw 1x1 64-64 @1/4", 64, 64, 64, 128, (1, 1), 1, (0, 0), 1, True),
    ("mpvit pw 1x1 128-128 @1/8", 128, 128, 32, 64, (1, 1), 1, (0, 0), 1, True),
]

MEM = [
    ("avg_pool2d 2x2 256ch @1/4", (1, 256, 64, 128), lambda t: F.avg_pool2d(t, 2)),
    ("avg_pool2d 4x4 256ch @1/4", (1, 256, 64, 128), lambda t: F.avg_pool2d(t, 4)),
    ("max_pool2d 3x3 s2 p1 64ch @1/2", (1, 64, 128, 256), lambda t: F.max_pool2d(t, 3, 2, 1)),
    ("interp bilinear ac 2ch 32x64->64x128", (1, 2, 32, 64),
     lambda t: F.interpolate(t, size=(64, 128), mode="bilinear", align_corners=True)),
    ("interp bilinear 256ch 64x128->128x256", (1, 256, 64, 128),
     lambda t: F.interpolate(t, size=(128, 256), mode="bilinear", align_corners=False)),
    ("interp nearest 256ch 64x128->128x256", (1, 256, 64, 128),
     lambda t: F.interpolate(t, size=(128, 256), mode="nearest")),
]

GRID = [
    ("grid_sample bilinear zeros 128ch 64x128", (1, 128, 64, 128), "zeros"),
    ("grid_sample bilinear border 3ch 256x512", (1, 3, 256, 512), "border"),
]

CPU_MODE = False


def time_it(f, reps=15, budget_s=2.0, warmup=2):
    if CPU_MODE:
        f()
        ms = []
        total = 0.0
        while len(ms) < 5 and (len(ms) < 3 or total < 2000):
            t0 = time.thread_time()
            f()
            ms.append((time.thread_time() - t0) * 1e3)
            total += ms[-1]
        ms.sort()
        return ms[len(ms) // 2], ms[0]
    for _ in range(warmup):
        f()
    ms = []
    start = time.perf_counter()
    while len(ms) < reps:
        t0 = time.perf_counter()
        f()
        ms.append((time.perf_counter() - t0) * 1e3)
        if len(ms) >= 3 and time.perf_counter() - start > budget_s:
            break
    ms.sort()
    return ms[len(ms) // 2], ms[0]


def load_ours(path):
    """gatedrccb's medians from a bench program's JSON, by (name, threads); empty without a path."""
    if not path:
        return {}
    return {(r["name"], r["threads"]): r["median_ms"] for r in json.load(open(path))["rows"]}


def write_rows(path, title, rows):
    """The rows as JSON, written to path + '.tmp' and renamed over path once complete."""
    with open(path + ".tmp", "w") as fh:
        json.dump({"title": title, "torch": torch.__version__, "rows": rows}, fh, indent=1)
    os.replace(path + ".tmp", path)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("ours", nargs="?", help="bench_conv's JSON output")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--filter", default="")
    ap.add_argument("--json", default="")
    ap.add_argument("--cpu", action="store_true")
    a = ap.parse_args()
    global CPU_MODE
    CPU_MODE = a.cpu
    if a.cpu:
        a.threads = 1
    torch.set_num_threads(a.threads)
    torch.manual_seed(1)
    ours = load_ours(a.ours)
    rows = []

    def report(name, med, mn, extra):
        ref = ours.get((name, a.threads))
        ratio = f"  torch/gatedrccb x{med / ref:.2f} (gatedrccb {ref:.3f} ms)" if ref else ""
        print(f"{name:40s} {a.threads} thr  median {med:9.3f} ms  min {mn:9.3f} ms  {extra}{ratio}", flush=True)
        rows.append({"name": name, "threads": a.threads, "median_ms": med, "min_ms": mn,
                     "ratio_torch_over_ours": (med / ref) if ref else 0})

    for (name, cin, cout, h, w, k, s, p, g, xgrad) in CONV:
        if a.filter and a.filter not in name:
            continue
        x = torch.randn(1, cin, h, w)
        wt = torch.randn(cout, cin // g, *k) * 0.1
        b = torch.randn(cout)
        ho = (h + 2 * p[0] - k[0]) // s + 1
        wo = (w + 2 * p[1] - k[1]) // s + 1
        gy = torch.randn(1, cout, ho, wo)
        flop = 2.0 * cout * ho * wo * (cin // g) * k[0] * k[1]

        def fwd():
            with torch.no_grad():
                return F.conv2d(x, wt, b, s, p, 1, g)

        def fwdbwd():
            xi = x.detach().requires_grad_(xgrad)
            wi = wt.detach().requires_grad_()
            bi = b.detach().requires_grad_()
            F.conv2d(xi, wi, bi, s, p, 1, g).backward(gy)

        med, mn = time_it(fwd)
        report(name + " fwd", med, mn, f"{flop / med * 1e-6:7.1f} GFLOP/s")
        med, mn = time_it(fwdbwd)
        total = flop * (3.0 if xgrad else 2.0)
        report(name + " fwd+bwd", med, mn, f"{total / med * 1e-6:7.1f} GFLOP/s")

    for (name, shape, f) in MEM:
        if a.filter and a.filter not in name:
            continue
        x = torch.randn(*shape)
        with torch.no_grad():
            y0 = f(x)
        gy = torch.randn(*y0.shape)
        nbytes = 4.0 * (x.numel() + y0.numel())

        def fwd():
            with torch.no_grad():
                return f(x)

        def fwdbwd():
            xi = x.detach().requires_grad_()
            f(xi).backward(gy)

        med, mn = time_it(fwd)
        report(name + " fwd", med, mn, f"{nbytes / med * 1e-6:6.2f} GB/s")
        med, mn = time_it(fwdbwd)
        report(name + " fwd+bwd", med, mn, f"{2 * nbytes / med * 1e-6:6.2f} GB/s")

    # grid_sample as bench_conv: identity grid (pixel centres) + N(0, 0.05^2), gradients for input and grid.
    for (name, shape, pad) in GRID:
        if a.filter and a.filter not in name:
            continue
        _, _, h, w = shape
        ys = (2 * torch.arange(h) + 1) / h - 1
        xs = (2 * torch.arange(w) + 1) / w - 1
        grid = torch.stack(torch.meshgrid(xs, ys, indexing="xy"), dim=-1).unsqueeze(0)
        grid = grid + 0.05 * torch.randn(grid.shape)
        x = torch.randn(*shape)
        gy = torch.randn(*shape)
        nbytes = 4.0 * (2 * x.numel() + grid.numel())

        def gfwd():
            with torch.no_grad():
                return F.grid_sample(x, grid, mode="bilinear", padding_mode=pad, align_corners=False)

        def gfwdbwd():
            xi = x.detach().requires_grad_()
            gi = grid.detach().requires_grad_()
            F.grid_sample(xi, gi, mode="bilinear", padding_mode=pad, align_corners=False).backward(gy)

        med, mn = time_it(gfwd)
        report(name + " fwd", med, mn, f"{nbytes / med * 1e-6:6.2f} GB/s")
        med, mn = time_it(gfwdbwd)
        report(name + " fwd+bwd", med, mn, f"{2 * nbytes / med * 1e-6:6.2f} GB/s")

    if a.json:
        write_rows(a.json, "torch_conv", rows)


if __name__ == "__main__":
    main()
