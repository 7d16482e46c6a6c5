#!/usr/bin/env python3
"""The peer of bench_norm_attention: the same norm and attention cases in PyTorch, on the same shapes.

Usage:  python3 bench/torch_norm_attention.py [bench_norm_attention.json] [--threads 2] [--json out.json]

Times forward and forward+backward (median after warm-up, like bench_util.hpp) with torch.set_num_threads(N).
Given bench_norm_attention's JSON it prints, per case, torch_time / gatedrccb_time for the rows with the same
name and thread count (> 1: gatedrccb is faster). PyTorch 1.13 has no fused linear attention or
scaled_dot_product_attention (2.0): both are composed the way LoFTR and the PyTorch 2 reference write them.
Run it right after bench_norm_attention on the same machine; the shared 2-core box drifts by ±30 %.
"""
import argparse
import math

import torch
import torch.nn.functional as F

from torch_conv import load_ours, time_it, write_rows  # the same timing and JSON (bench/ is the script's directory)


def linear_attention(q, k, v):
    # LoFTR's LinearAttention (docs/CRESTEREO.md): phi = elu + 1, values scaled by 1/S and back.
    Q, K = F.elu(q) + 1, F.elu(k) + 1
    S = v.size(1)
    values = v / S
    KV = torch.einsum("nshd,nshv->nhdv", K, values)
    Z = 1 / (torch.einsum("nlhd,nhd->nlh", Q, K.sum(dim=1)) + 1e-6)
    return torch.einsum("nlhd,nhdv,nlh->nlhv", Q, KV, Z) * S


def sdpa(q, k, v):
    return torch.softmax(q @ k.transpose(-2, -1) / math.sqrt(q.size(-1)), dim=-1) @ v


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("ours", nargs="?", help="bench_norm_attention's JSON output")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--json", default="")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(1)
    ours = load_ours(a.ours)
    rows = []

    def report(name, f, reps=9):
        med, mn = time_it(f, reps, budget_s=1.5)
        ref = ours.get((name, a.threads))
        ratio = f"  torch/gatedrccb x{med / ref:.2f} (gatedrccb {ref:.3f} ms)" if ref else ""
        print(f"{name:36s} {a.threads} thr  median {med:9.3f} ms  min {mn:9.3f} ms{ratio}", flush=True)
        rows.append({"name": name, "threads": a.threads, "median_ms": med, "min_ms": mn,
                     "ratio_torch_over_ours": (med / ref) if ref else 0})

    img = torch.randn(1, 64, 128, 256)
    w64, b64 = torch.randn(64), torch.randn(64)
    tok = torch.randn(1, 4096, 256)
    w256, b256 = torch.randn(256), torch.randn(256)
    q, k, v = (torch.randn(1, 2048, 8, 32) for _ in range(3))
    g_img, g_tok, g_q = torch.randn(img.shape), torch.randn(tok.shape), torch.randn(q.shape)

    def fwd(f):
        def run():
            with torch.no_grad():
                return f()
        return run

    def leaf(t):
        return t.detach().clone().requires_grad_()

    report("batch_norm train fwd", fwd(lambda: F.batch_norm(img, None, None, w64, b64, training=True)))
    xi, wi = leaf(img), leaf(w64)
    report("batch_norm train fwd+bwd",
           lambda: F.batch_norm(xi, None, None, wi, b64, training=True).backward(g_img))
    report("instance_norm fwd", fwd(lambda: F.instance_norm(img)))
    report("group_norm G=8 fwd", fwd(lambda: F.group_norm(img, 8, w64, b64)))
    report("instance_norm fwd+bwd", lambda: F.instance_norm(xi).backward(g_img))
    report("group_norm G=8 fwd+bwd", lambda: F.group_norm(xi, 8, wi, b64).backward(g_img))
    report("layer_norm fwd", fwd(lambda: F.layer_norm(tok, (256,), w256, b256)))
    ti, w2 = leaf(tok), leaf(w256)
    report("layer_norm fwd+bwd", lambda: F.layer_norm(ti, (256,), w2, b256).backward(g_tok))
    report("linear_attention fwd", fwd(lambda: linear_attention(q, k, v)))
    qi, ki, vi = leaf(q), leaf(k), leaf(v)
    report("linear_attention fwd+bwd", lambda: linear_attention(qi, ki, vi).backward(g_q))
    sq, sk, sv = (t.reshape(1, 8, 2048, 32) for t in (q, k, v))
    report("scaled_dot_product_attention fwd", fwd(lambda: sdpa(sq, sk, sv)), reps=5)

    if a.json:
        write_rows(a.json, "torch_norm_attention", rows)


if __name__ == "__main__":
    main()
