#!/usr/bin/env python3
"""The PyTorch peer of the C++ CREStereo benchmark: the public PyTorch port ibaiGorordo/CREStereo-Pytorch on the CPU.

Usage:
    python3 bench/torch_crestereo.py --port /tmp/crestereo_port [--cases a,b,...] [--threads 1,2]
                                     [--reps N] [--json out.json]

Cases (each one runs in its own child process, so the peak RSS is that case's alone):
    forward_256x512_it10     eval, no_grad, one pass, iters=10, input 1x3x256x512
    twopass_384x512_it20     eval, no_grad, the official two-pass recipe at 384x512: both images resized to
                             192x256 (bilinear, align_corners=True), pass 1 iters=20, then the full pair with
                             flow_init = pass 1, iters=20
    train_step_128x256_it10  train mode, one step: forward iters=10 (20 predictions: iters//2 = 5 at 1/16,
                             5 at 1/8, iters = 10 at 1/4), the CREStereo L1 sequence loss,
                             backward, torch.optim.Adam(lr=4e-4) step
Weights: the deterministic formula weights of scripts/crestereo_fixtures.py (no RNG), the same the C++ side
computes; inputs: that script's integer test pattern at the case's size (right = left shifted by 4 pixels).
The train step's ground truth is seeded random (torch.manual_seed(0)): disparity d ~ U[0, 32) as [d, 0],
valid everywhere; the loss is sum_i 0.8**(n-1-i) * mean|pred_i - gt| over all n predictions (at 128x256, a
multiple of 16, every prediction has the full size; the script checks it).

Timing: --warmup untimed runs (default 1), then the median of --reps runs (default 3) of wall-clock
time.perf_counter, with torch.set_num_threads(t) for each t in --threads; the JSON also holds every time and
the median process CPU time (user + sys over all threads, cpu_s_median), which says more than wall time on an
overloaded machine. The peak RSS is the child's VmHWM (/proc/self/status)
at its end: it includes the Python interpreter, torch and the model (base_rss_MiB in the JSON is the RSS
before the first run). One line per case and thread count:  case threads median_s peak_rss_MiB
Needs a python3 with torch >= 1.10 (Debian's python3-torch works; the children use the same interpreter).
"""
import argparse
import json
import os
import resource
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
CASES = ["forward_256x512_it10", "twopass_384x512_it20", "train_step_128x256_it10"]


def vm_kib(key):
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(key + ":"):
                return int(line.split()[1])
    return -1


def child(args):
    import torch
    import torch.nn.functional as F

    sys.path.insert(0, os.path.join(HERE, "..", "scripts"))
    import crestereo_fixtures as cf

    torch.set_num_threads(args.threads)
    nets = cf.load_port(args.port)
    model = cf.build_model(nets)
    cf.set_formula_weights(model)
    case = args.child

    if case == "forward_256x512_it10":
        left, right = cf.images(256, 512)
        model.eval()
        model.test_mode = True

        def run():
            with torch.no_grad():
                out = model(left, right, iters=10)
            assert out.shape == (1, 2, 256, 512), out.shape
    elif case == "twopass_384x512_it20":
        left, right = cf.images(384, 512)
        model.eval()
        model.test_mode = True

        def run():
            with torch.no_grad():
                hl, hr = cf.half_pair(left, right)
                p1 = model(hl, hr, iters=20)
                out = model(left, right, iters=20, flow_init=p1)
            assert out.shape == (1, 2, 384, 512), out.shape
    elif case == "train_step_128x256_it10":
        left, right = cf.images(128, 256)
        model.train()
        model.test_mode = False
        torch.manual_seed(0)
        d = torch.rand(1, 1, 128, 256) * 32.0
        gt = torch.cat([d, torch.zeros_like(d)], dim=1)
        opt = torch.optim.Adam(model.parameters(), lr=4e-4)

        def run():
            opt.zero_grad(set_to_none=True)
            preds = model(left, right, iters=10)
            n = len(preds)
            assert n == 20, n
            loss = 0.0
            for i, p in enumerate(preds):
                assert p.shape == gt.shape, (i, p.shape)
                loss = loss + 0.8 ** (n - 1 - i) * (p - gt).abs().mean()
            loss.backward()
            opt.step()
            run.loss = float(loss)
        run.loss = None
    else:
        sys.exit(f"unknown case {case}")

    def cpu_s():
        ru = resource.getrusage(resource.RUSAGE_SELF)
        return ru.ru_utime + ru.ru_stime

    base = vm_kib("VmRSS")
    for _ in range(args.warmup):
        run()
    times, cpus = [], []
    for _ in range(args.reps):
        c0 = cpu_s()
        t0 = time.perf_counter()
        run()
        times.append(time.perf_counter() - t0)
        cpus.append(cpu_s() - c0)
    times_sorted = sorted(times)
    res = {
        "case": case,
        "threads": args.threads,
        "median_s": times_sorted[len(times_sorted) // 2],
        "min_s": times_sorted[0],
        "times_s": times,
        "cpu_s_median": sorted(cpus)[len(cpus) // 2],
        "peak_rss_MiB": vm_kib("VmHWM") / 1024.0,
        "base_rss_MiB": base / 1024.0,
        "torch": torch.__version__,
    }
    if getattr(run, "loss", None) is not None:
        res["last_loss"] = run.loss
    print("RESULT " + json.dumps(res), flush=True)


def main():
    ap = argparse.ArgumentParser(description="CREStereo PyTorch-port CPU benchmark (peer of the C++ one)")
    ap.add_argument("--port", required=True, help="checkout of ibaiGorordo/CREStereo-Pytorch (holds nets/)")
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated subset of " + ", ".join(CASES))
    ap.add_argument("--threads", default="1,2", help="comma-separated thread counts")
    ap.add_argument("--reps", type=int, default=3, help="timed runs after the warm-up (median reported)")
    ap.add_argument("--warmup", type=int, default=1, help="untimed runs first")
    ap.add_argument("--json", default=None, help="write the results to this file")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args, _ = ap.parse_known_args()

    if args.child:
        args.threads = int(args.threads)
        child(args)
        return

    cases = [c for c in args.cases.split(",") if c]
    for c in cases:
        if c not in CASES:
            sys.exit(f"unknown case '{c}' (known: {', '.join(CASES)})")
    threads = [int(t) for t in args.threads.split(",") if t]
    results = []
    print("case threads median_s peak_rss_MiB", flush=True)
    for c in cases:
        for t in threads:
            cmd = [sys.executable, os.path.abspath(__file__), "--port", args.port, "--child", c,
                   "--threads", str(t), "--reps", str(args.reps), "--warmup", str(args.warmup)]
            p = subprocess.run(cmd, capture_output=True, text=True)
            line = [ln for ln in p.stdout.splitlines() if ln.startswith("RESULT ")]
            if p.returncode != 0 or not line:
                print(f"{c} {t} FAILED (exit {p.returncode})\n{p.stderr[-2000:]}", file=sys.stderr, flush=True)
                continue
            r = json.loads(line[-1][len("RESULT "):])
            results.append(r)
            print(f"{c} {t} {r['median_s']:.3f} {r['peak_rss_MiB']:.0f}", flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=1)


if __name__ == "__main__":
    main()
