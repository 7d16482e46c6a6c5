#!/usr/bin/env python3
"""The PyTorch peer of bench_gated_rccb's MPViT cases: the public MPViT-small backbone (youngwanLEE/MPViT, mpvit.py)
on the CPU, forward_features of one 1x3xHxW image.

Usage:
    /usr/bin/python3 bench/torch_mpvit.py --src DIR_WITH_MPVIT_PY [--cases fwd,train] [--size 256x512]
                                          [--threads 1,2] [--repeats 3] [--warmup 1] [--json out.json]

DIR_WITH_MPVIT_PY holds the unmodified public mpvit.py (e.g. the root of a clone of
`https://github.com/youngwanLEE/MPViT`, at e2d86e6 for bench/gated_rccb.md's figures); nothing of it is in
this repository, it is imported from that path. Its imports of einops and timm are satisfied by the tiny stand-ins
below when those packages are missing (as tests/models_mpvit/fixtures/make_fixtures.py explains): einops.rearrange
for the two patterns ConvRelPosEnc uses, timm's DropPath (identity: the drop-path rate is 0), trunc_normal_,
register_model and the ImageNet constants. None of them touches a parameter or the forward at drop-path rate 0.

Cases (each in its own child process, so the peak RSS is that case's alone), the same as bench_gated_rccb's
mpvit-fwd-HxW and mpvit-train-HxW:
    fwd    eval, torch.no_grad(), model.forward_features(x)
    train  training mode, loss = forward_features(x).mean(), backward (parameter grads cleared before each run)
Model: mpvit_small(num_classes=1000) with its default init (torch.manual_seed(0)); the classifier head exists but
forward_features does not run it. Input: torch.rand(1, 3, H, W) (seed 0).

Timing: --warmup untimed runs, then --repeats runs of wall time (time.perf_counter) with torch.set_num_threads(t);
the median and every time. The peak RSS is getrusage(RUSAGE_SELF).ru_maxrss of the child at its end: interpreter,
torch, the model and every run (base_rss_MiB: the RSS after the model and the input were built). One line per case
and thread count:
    RESULT case=mpvit-<case>-HxW threads=T median_s=... min_s=... repeats=R warmup=W peak_rss_MiB=...
           model_rss_MiB=... params=... times=... cpu_median_s=... cpu_times=...
(cpu_*: the process CPU time, user + system over all threads, of each timed run, time.process_time.)
blas=: the libblas the child loaded. Debian's python3-torch 1.13 (BLAS_INFO=generic) runs nn.Linear (addmm) on the
generic libblas.so.3, which is netlib's reference BLAS unless an optimised one is installed; MPViT's MLPs and
projections are Linear layers, so that BLAS decides the peer's time (bench/gated_rccb.md). To time the peer with
OpenBLAS without touching the system, unpack Debian's libopenblas0-openmp (`apt-get download`, `dpkg -x`) and run
with LD_LIBRARY_PATH=<unpacked>/usr/lib/x86_64-linux-gnu/openblas-openmp (the children inherit it; the child sets
OPENBLAS_NUM_THREADS to its thread count). Prefer the OpenMP build: libopenblas0-pthread keeps its own pool of
threads beside torch's OpenMP ones, 4 busy threads on 2 cores at --threads 2.
On a machine shared with other jobs, run 2-thread comparisons with OMP_WAIT_POLICY=PASSIVE on both sides (torch's
OpenMP is libgomp, as ours): with the default spin-wait, a loaded machine slows 2-thread runs by up to 16x.
Needs a python3 with torch (Debian's python3-torch 1.13 at /usr/bin/python3).
"""
import argparse
import json
import os
import resource
import subprocess
import sys
import time
import types


def rss_mib():
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return -1.0


def install_stand_ins():
    """Tiny stand-ins for einops and timm, only where the real packages are missing."""
    import torch

    try:
        import einops  # noqa: F401
    except ImportError:
        einops = types.ModuleType("einops")

        def rearrange(x, pattern, **kw):
            if pattern == "B h (H W) Ch -> B (h Ch) H W":
                B, h, N, Ch = x.shape
                return x.transpose(2, 3).reshape(B, h * Ch, kw["H"], kw["W"])
            if pattern == "B (h Ch) H W -> B h (H W) Ch":
                B, C, H, W = x.shape
                h = kw["h"]
                return x.reshape(B, h, C // h, H * W).transpose(2, 3)
            raise NotImplementedError(pattern)

        einops.rearrange = rearrange
        sys.modules["einops"] = einops
    try:
        import timm  # noqa: F401
    except ImportError:
        timm = types.ModuleType("timm")
        data = types.ModuleType("timm.data")
        data.IMAGENET_DEFAULT_MEAN = (0.485, 0.456, 0.406)
        data.IMAGENET_DEFAULT_STD = (0.229, 0.224, 0.225)
        models = types.ModuleType("timm.models")
        layers = types.ModuleType("timm.models.layers")
        registry = types.ModuleType("timm.models.registry")

        class DropPath(torch.nn.Module):
            def __init__(self, p=0.0):
                super().__init__()
                assert p == 0.0, "the stand-in DropPath is the identity (rate 0)"

            def forward(self, x):
                return x

        layers.DropPath = DropPath
        layers.trunc_normal_ = lambda t, mean=0.0, std=1.0, a=-2.0, b=2.0: torch.nn.init.trunc_normal_(
            t, mean=mean, std=std, a=a, b=b)
        registry.register_model = lambda f: f
        timm.data, timm.models = data, models
        models.layers, models.registry = layers, registry
        for name, mod in [("timm", timm), ("timm.data", data), ("timm.models", models),
                          ("timm.models.layers", layers), ("timm.models.registry", registry)]:
            sys.modules[name] = mod


def blas_library():
    """The libblas that the process loaded (Debian's torch links the generic libblas.so.3: netlib's reference BLAS
    unless LD_LIBRARY_PATH or the alternatives point at an optimised one)."""
    with open("/proc/self/maps") as fh:
        for line in fh:
            path = line.split()[-1]
            if "libblas" in path or "openblas" in path or "libmkl" in path:
                return os.path.realpath(path)
    return "none"


def child(args):
    # An OpenBLAS in LD_LIBRARY_PATH reads its thread count at load; Debian's torch (BLAS_INFO=generic) does not set it.
    os.environ["OPENBLAS_NUM_THREADS"] = str(args.threads)
    import torch

    torch.set_num_threads(args.threads)
    install_stand_ins()
    sys.path.insert(0, os.path.abspath(args.src))
    import mpvit

    torch.manual_seed(0)
    model = mpvit.mpvit_small()
    h, w = (int(v) for v in args.size.split("x"))
    x = torch.rand(1, 3, h, w)
    params = sum(p.numel() for p in model.parameters())
    case = args.child
    if case == "fwd":
        model.eval()

        def run():
            with torch.no_grad():
                y = model.forward_features(x)
            assert y.shape[1] == 288, y.shape
    elif case == "train":
        model.train()

        def run():
            model.zero_grad(set_to_none=True)
            loss = model.forward_features(x).mean()
            loss.backward()
    else:
        raise SystemExit("unknown case " + case)
    base = rss_mib()
    for _ in range(args.warmup):
        run()
    times, cpu = [], []
    for _ in range(args.repeats):
        c0, t0 = time.process_time(), time.perf_counter()
        run()
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    s = sorted(times)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print("RESULT case=mpvit-%s-%s threads=%d median_s=%.4f min_s=%.4f repeats=%d warmup=%d peak_rss_MiB=%.1f "
          "model_rss_MiB=%.1f params=%d times=%s cpu_median_s=%.4f cpu_times=%s blas=%s"
          % (case, args.size, args.threads, s[len(s) // 2], s[0], args.repeats, args.warmup, peak, base, params,
             ",".join("%.6f" % t for t in times), sorted(cpu)[len(cpu) // 2], ",".join("%.6f" % t for t in cpu),
             blas_library()), flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--src", required=True, help="directory holding the public mpvit.py")
    ap.add_argument("--cases", default="fwd,train")
    ap.add_argument("--size", default="256x512")
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--warmup", type=int, default=1)
    ap.add_argument("--json")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--threads-one", type=int, dest="threads_one", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        args.threads = args.threads_one
        return child(args)
    rows = []
    for case in args.cases.split(","):
        for t in (int(v) for v in args.threads.split(",")):
            cmd = [sys.executable, os.path.abspath(__file__), "--src", args.src, "--size", args.size,
                   "--repeats", str(args.repeats), "--warmup", str(args.warmup), "--child", case,
                   "--threads-one", str(t)]
            out = subprocess.run(cmd, check=True, stdout=subprocess.PIPE, universal_newlines=True).stdout
            sys.stdout.write(out)
            sys.stdout.flush()
            for line in out.splitlines():
                if line.startswith("RESULT "):
                    rows.append({k: v for k, v in (f.split("=", 1) for f in line.split()[1:])})
    if args.json:
        with open(args.json + ".tmp", "w") as fh:
            json.dump({"title": "MPViT-small (PyTorch %s)" % __import__("torch").__version__, "rows": rows}, fh,
                      indent=1)
        os.replace(args.json + ".tmp", args.json)


if __name__ == "__main__":
    main()
