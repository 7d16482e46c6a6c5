#!/usr/bin/env python3
"""Times bench_correlation's cases composed from PyTorch ops (grid_sample, pad, multiply, mean), the way the
PyTorch port of CREStereo builds its AGCL, and prints the ratio to bench_correlation's fused kernels.

    bench_correlation --quick --json corr.json
    python3 bench/torch_correlation.py corr.json [--threads 1,2] [--filter TEXT]

Reads the case names ("C256 96x128 g4 1x9 sample+off", "convex_upsample 2x96x128 f4") and passes from the JSON,
builds the same inputs (smooth stereo-like flow, small offsets, float32, N = 1), times fwd / bwd / fwd+bwd with
torch.set_num_threads(t), and prints PyTorch's median, bench_correlation's median and their ratio (> 1: the fused
kernel is faster). Run both on the same machine, back to back: absolute times move by +-30 % here.
"""
import argparse
import json
import re
import statistics
import sys
import time

try:
    import torch
    import torch.nn.functional as F
except ImportError:  # pragma: no cover
    sys.exit("torch_correlation.py: PyTorch is not installed (apt-get install python3-torch)")


def parse_case(name):
    m = re.match(r"C(\d+) (\d+)x(\d+) g(\d+) (\d+)x(\d+) (sample\+off|sample|warp)$", name)
    if not m:
        return None
    c, h, w, g, rows, cols, mode = m.groups()
    return dict(C=int(c), H=int(h), W=int(w), groups=int(g), rows=int(rows), cols=int(cols),
                mode="warp" if mode == "warp" else "sample", offsets=mode == "sample+off")


def inputs(cs):
    gen = torch.Generator().manual_seed(42)
    C, H, W, K = cs["C"], cs["H"], cs["W"], cs["rows"] * cs["cols"]
    left = torch.randn(1, C, H, W, generator=gen)
    right = torch.randn(1, C, H, W, generator=gen)
    ys, xs = torch.meshgrid(torch.arange(H, dtype=torch.float32), torch.arange(W, dtype=torch.float32), indexing="ij")
    flow = torch.stack([-6.0 + 4.0 * torch.sin(0.05 * xs + 0.03 * ys), 0.5 * torch.cos(0.04 * xs)])[None]
    off = torch.randn(1, 2 * K, H, W, generator=gen) * 0.3 if cs["offsets"] else None
    return left, right, flow, off


def norm_grid(q, h, w):
    # pixel coordinates N×2×H×W -> grid_sample's N×H×W×2, align_corners=True
    scale = torch.tensor([2.0 / (w - 1), 2.0 / (h - 1)]).view(1, 2, 1, 1)
    return (q * scale - 1).permute(0, 2, 3, 1)


def agcl(left, right, flow, off, cs):
    N, C, H, W = left.shape
    G, rows, cols, K = cs["groups"], cs["rows"], cs["cols"], cs["rows"] * cs["cols"]
    ys, xs = torch.meshgrid(torch.arange(H, dtype=left.dtype), torch.arange(W, dtype=left.dtype), indexing="ij")
    base = torch.stack([xs, ys])[None]
    per_k = []
    if cs["mode"] == "sample":
        at = base + flow
        for k in range(K):
            q = at + torch.tensor([k % cols - cols // 2, k // cols - rows // 2], dtype=left.dtype).view(1, 2, 1, 1)
            if off is not None:
                q = q + off[:, 2 * k:2 * k + 2]
            s = F.grid_sample(right, norm_grid(q, H, W), mode="bilinear", padding_mode="zeros", align_corners=True)
            per_k.append((left * s).view(N, G, C // G, H, W).mean(2))
    else:
        warped = F.grid_sample(right, norm_grid(base + flow, H, W), mode="bilinear", padding_mode="zeros",
                               align_corners=True)
        padded = F.pad(warped, (cols // 2, cols // 2, rows // 2, rows // 2), mode="replicate")
        for k in range(K):
            dy, dx = k // cols, k % cols
            crop = padded[:, :, dy:dy + H, dx:dx + W]
            per_k.append((left * crop).view(N, G, C // G, H, W).mean(2))
    return torch.stack(per_k, 2).reshape(N, G * K, H, W)


def convex(flow, mask, f):
    N, C, H, W = flow.shape
    m = torch.softmax(mask.view(N, 1, 9, f, f, H, W), dim=2)
    up = F.unfold(f * flow, [3, 3], padding=1).view(N, C, 9, 1, 1, H, W)
    s = torch.sum(m * up, dim=2)
    return s.permute(0, 1, 4, 2, 5, 3).reshape(N, C, f * H, f * W)


def timeit(fn, budget=1.0, reps=15):
    fn()
    ms = []
    start = time.perf_counter()
    while len(ms) < reps:
        r = fn()
        ms.append(r)
        if len(ms) >= 3 and time.perf_counter() - start > budget:
            break
    return statistics.median(ms)


def run_pass(make, fn, pass_):
    def once():
        args = [a.detach().requires_grad_(pass_ != "fwd") if a is not None else None for a in make()]
        t0 = time.perf_counter()
        if pass_ == "fwd":
            with torch.no_grad():
                fn(*args)
            return (time.perf_counter() - t0) * 1e3
        y = fn(*args)
        t1 = time.perf_counter()
        y.backward(torch.ones_like(y))
        t2 = time.perf_counter()
        return (t2 - t1) * 1e3 if pass_ == "bwd" else (t2 - t0) * 1e3
    return once


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("json")
    ap.add_argument("--threads", default="")
    ap.add_argument("--filter", default="")
    ap.add_argument("--budget", type=float, default=1.0)
    a = ap.parse_args()
    rows = json.load(open(a.json))["rows"]
    want_threads = {int(t) for t in a.threads.split(",") if t}
    print(f"{'case':34} {'pass':7} thr {'torch ms':>10} {'fused ms':>10} {'ratio':>7}")
    for r in rows:
        name, pass_, thr = r["name"], r["pass"], r["threads"]
        if pass_ not in ("fwd", "bwd", "fwd+bwd") or (want_threads and thr not in want_threads):
            continue
        if a.filter and a.filter not in name:
            continue
        torch.set_num_threads(thr)
        if name.startswith("convex_upsample"):
            gen = torch.Generator().manual_seed(7)
            fl, mk = torch.randn(1, 2, 96, 128, generator=gen), torch.randn(1, 144, 96, 128, generator=gen)
            t = timeit(run_pass(lambda: [fl, mk], lambda x, m: convex(x, m, 4), pass_), a.budget)
        else:
            cs = parse_case(name)
            if cs is None:
                continue
            ins = inputs(cs)
            t = timeit(run_pass(lambda: list(ins), lambda l, rr, f, o: agcl(l, rr, f, o, cs), pass_), a.budget)
        print(f"{name:34} {pass_:7} {thr:3d} {t:10.3f} {r['median_ms']:10.3f} {t / r['median_ms']:7.1f}x",
              flush=True)


if __name__ == "__main__":
    main()
