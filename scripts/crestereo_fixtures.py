#!/usr/bin/env python3
"""CREStereo parity fixtures from the public PyTorch port ibaiGorordo/CREStereo-Pytorch.

Usage:
    python3 scripts/crestereo_fixtures.py --port /tmp/crestereo_port [--out tests/models/fixtures]
                                          [--debug-dir /tmp/crestereo_debug] [--port-commit HASH]

Getting the port (only its nets/ package is needed; some of its test-data blobs are LFS-like and may be
absent from a mirror, so archive just nets/):
    git clone https://github.com/ibaiGorordo/CREStereo-Pytorch  (or use a bare mirror as $G)
    mkdir -p /tmp/crestereo_port && git --git-dir=$G archive HEAD nets | tar -x -C /tmp/crestereo_port
    git --git-dir=$G rev-parse HEAD > /tmp/crestereo_port/COMMIT
The port's code is imported from --port at run time; nothing of it lives in this repository. It needs a
python3 with torch >= 1.10 and numpy (Debian's python3-torch 1.13 works: run it with /usr/bin/python3 when
another python3 is first on PATH).

Everything is deterministic without any RNG, so the C++ side can rebuild the same model and inputs:

Weights.  The port's state_dict (94 tensors, 5,432,948 parameters) in model.state_dict() order; tensor p
(0-based) and flat row-major element e get
    h = (e * 2654435761 + (p + 1) * 97531) mod 2**32
    h = ((h ^ (h >> 15)) * 2246822519) mod 2**32
    h = h ^ (h >> 13)
    u = (h mod 2049) - 1024
    name has "norm" and ends ".weight":  v = 1 + ((h mod 257) - 128) * 2**-9     (the LoFTR LayerNorms)
    name has "norm" and ends ".bias":    v = u * 2**-13
    >= 2 dims:  fan_in = numel / shape[0], k = least k >= 0 with 4**k >= fan_in, v = u * 2**-(10 + k)
    1-D bias:   v = u * 2**-14
All values are exact in float16 and float32 (not in bfloat16, which keeps 8 significant bits).

Inputs.  Batch 1, 3 channels, integer values 0..255:
    P(c, y, x) = (7 x^2 + 3 y^2 + 5 x y + 85 c + 11 x + 13 y) mod 256
    left[0, c, y, x] = P(c, y, x),  right[0, c, y, x] = P(c, y, x + 4),  H = 72, W = 104.

Cases (float32 .npy, written to --out, listed with shapes/sums in manifest.txt):
    onepass_iters4.npy     eval, model(left, right, iters=4) -> 1x2x72x104 (the final flow_up)
    twopass_pass1.npy      eval, half-size pair (bilinear, align_corners=True, to H//2 x W//2), iters=4
    twopass_iters4.npy     eval, model(left, right, iters=4, flow_init=pass1)
    train_iters2_<i>.npy   train mode, iters=2: the whole prediction list (1/16, 1/8, 1/4, 1/4); the
                           1/16 prediction is 64x96 here (72 and 104 are not multiples of 16), so the
                           entries are stored one file each.
The port returns only the final flow_up when its constructor flag test_mode is True and the whole list
otherwise (model.eval() does not change what it returns); this script builds Model(test_mode=False) and sets
model.test_mode per case.

--debug-dir writes intermediates of the one-pass case (see README.txt written there); not for committing.
"""
import argparse
import os
import subprocess
import sys

import numpy as np
import torch
import torch.nn.functional as F

EXPECTED_TENSORS = 94
EXPECTED_PARAMS = 5432948
H, W = 72, 104
ITERS = 4
TRAIN_ITERS = 2


# ----------------------------------------------------------------------------------------------------------
# Port loading
# ----------------------------------------------------------------------------------------------------------
def load_port(port_dir):
    """Import the port's nets package from port_dir (returns the nets module)."""
    port_dir = os.path.abspath(port_dir)
    if not os.path.isfile(os.path.join(port_dir, "nets", "crestereo.py")):
        sys.exit(f"error: {port_dir}/nets/crestereo.py not found (pass --port, the port's checkout)")
    if port_dir not in sys.path:
        sys.path.insert(0, port_dir)
    import nets  # noqa: E402  (the port's package)
    return nets


def port_commit(port_dir, override=None):
    if override:
        return override
    try:
        out = subprocess.run(["git", "-C", port_dir, "rev-parse", "HEAD"], capture_output=True, text=True)
        if out.returncode == 0 and out.stdout.strip():
            return out.stdout.strip()
    except OSError:
        pass
    f = os.path.join(port_dir, "COMMIT")
    if os.path.isfile(f):
        with open(f) as fh:
            return fh.read().strip()
    return "unknown"


def build_model(nets):
    """The port's model as its README uses it (max_disp only sets an unused attribute)."""
    return nets.Model(max_disp=192, mixed_precision=False, test_mode=False)


# ----------------------------------------------------------------------------------------------------------
# Formula weights and inputs
# ----------------------------------------------------------------------------------------------------------
def formula_values(p, name, shape):
    """The value formula above, for tensor index p with this name and shape (float32 numpy array)."""
    shape = tuple(int(s) for s in shape)
    n = 1
    for s in shape:
        n *= s
    M = np.uint64(0xFFFFFFFF)
    e = np.arange(n, dtype=np.uint64)
    h = (e * np.uint64(2654435761) + np.uint64((p + 1) * 97531)) & M
    h = ((h ^ (h >> np.uint64(15))) * np.uint64(2246822519)) & M
    h = h ^ (h >> np.uint64(13))
    u = (h % np.uint64(2049)).astype(np.int64) - 1024
    if "norm" in name and name.endswith(".weight"):
        v = 1.0 + ((h % np.uint64(257)).astype(np.int64) - 128) * 2.0 ** -9
    elif "norm" in name and name.endswith(".bias"):
        v = u * 2.0 ** -13
    elif len(shape) >= 2:
        fan_in = n // shape[0]
        k = 0
        while 4 ** k < fan_in:
            k += 1
        v = u * 2.0 ** -(10 + k)
    else:
        v = u * 2.0 ** -14
    return v.reshape(shape).astype(np.float32)


def set_formula_weights(model):
    """Overwrite every state_dict tensor with the formula; returns [(name, shape)] in state_dict order."""
    sd = model.state_dict()
    listing = []
    with torch.no_grad():
        for p, (name, t) in enumerate(sd.items()):
            vals = formula_values(p, name, t.shape)
            t.copy_(torch.from_numpy(vals))
            listing.append((name, tuple(t.shape)))
    return listing


def pattern(c, y, x):
    return (7 * x * x + 3 * y * y + 5 * x * y + 85 * c + 11 * x + 13 * y) % 256


def images(h=H, w=W, shift=4):
    c = np.arange(3).reshape(3, 1, 1)
    y = np.arange(h).reshape(1, h, 1)
    x = np.arange(w).reshape(1, 1, w)
    left = pattern(c, y, x).astype(np.float32)[None]
    right = pattern(c, y, x + shift).astype(np.float32)[None]
    return torch.from_numpy(left), torch.from_numpy(right)


def half_pair(left, right):
    h, w = left.shape[2] // 2, left.shape[3] // 2
    return [F.interpolate(t, size=(h, w), mode="bilinear", align_corners=True) for t in (left, right)]


def check_state_dict(listing):
    total = sum(int(np.prod(s)) for _, s in listing)
    ok = len(listing) == EXPECTED_TENSORS and total == EXPECTED_PARAMS
    return ok, total


# ----------------------------------------------------------------------------------------------------------
# Debug intermediates (monkeypatching the port's module namespace and forward hooks; nothing is edited)
# ----------------------------------------------------------------------------------------------------------
class Recorder:
    def __init__(self):
        self.items = []  # (name, array, description)

    def add(self, name, t, desc):
        a = t.detach().cpu().float().numpy().astype(np.float32)
        self.items.append((name, np.ascontiguousarray(a), desc))


def install_debug_hooks(model, rec):
    import nets.crestereo as cre  # the port's module (already on sys.path)

    orig_agcl = cre.AGCL
    orig_pe = cre.PositionEncodingSine
    level_names = ["1/4", "1/8", "1/16"]  # creation order in forward: corr_fn, corr_fn_dw8, corr_fn_att_dw16
    tag = {"1/4": "4", "1/8": "8", "1/16": "16"}
    state = {"agcl": 0, "pe": 0, "upd": 0, "cross": 0, "upd_levels": []}

    class RecAGCL(orig_agcl):
        def __init__(self, fmap1, fmap2, att=None):
            super().__init__(fmap1, fmap2, att)
            self.level = level_names[state["agcl"] % 3]
            state["agcl"] += 1
            self.ncalls = 0
            if self.level == "1/16":
                rec.add("fmap1_dw16_selfatt", fmap1, "1/16 left features after pos-enc + self-attention (NCHW)")
                rec.add("fmap2_dw16_selfatt", fmap2, "1/16 right features after pos-enc + self-attention (NCHW)")
            elif self.level == "1/8":
                rec.add("fmap1_dw8", fmap1, "avg_pool2d(fmap1, 2)")
                rec.add("fmap2_dw8", fmap2, "avg_pool2d(fmap2, 2)")

        def __call__(self, flow, extra_offset, small_patch=False, iter_mode=False):
            out = super().__call__(flow, extra_offset, small_patch=small_patch, iter_mode=iter_mode)
            if self.ncalls == 0:
                t = tag[self.level]
                state["upd_levels"].append(self.level)
                rec.add(f"corr{t}_flow_in_0", flow, f"flow fed to the first {self.level} correlation")
                if extra_offset is not None:
                    rec.add(f"offset_dw{t}", extra_offset,
                            f"{self.level} search offsets after range*(sigmoid-0.5)*2 (N x 18 x H x W)")
                rec.add(f"corr{t}_0", out, f"first {self.level} correlation (small_patch={small_patch}, 36 ch)")
            self.ncalls += 1
            return out

    class RecPE(orig_pe):
        def forward(self, x):
            out = super().forward(x)
            side = "fmap1" if state["pe"] % 2 == 0 else "fmap2"
            state["pe"] += 1
            rec.add(f"{side}_dw16_posenc", out, "1/16 features after PositionEncodingSine (NCHW)")
            rec.add(f"posenc_pe_{side}", self.pe[:, :, :x.size(2), :x.size(3)], "the added sine table")
            return out

    cre.AGCL = RecAGCL
    cre.PositionEncodingSine = RecPE

    def fnet_hook(mod, inp, out):
        f1, f2 = out
        rec.add("fmap1", f1, "fnet output, left (1/4)")
        rec.add("fmap2", f2, "fnet output, right (1/4)")
        net, inp_ = torch.split(f1, [128, 128], dim=1)
        rec.add("net_dw4", torch.tanh(net), "tanh(fmap1[:, :128]) (initial hidden state, 1/4)")
        rec.add("inp_dw4", torch.relu(inp_), "relu(fmap1[:, 128:]) (context, 1/4)")

    def conv_off_hook(t):
        def hook(mod, inp, out):
            rec.add(f"offset_dw{t}_raw", out, f"conv_offset_{t} output before the sigmoid mapping")
        return hook

    def cross_hook(mod, inp, out):
        if state["cross"] == 0:
            f0, f1 = out
            n, l, c = f0.shape
            hh = H // 16
            ww = l // hh
            rec.add("cross_att_left_0", f0.reshape(n, hh, ww, c).permute(0, 3, 1, 2),
                    "first cross-attention output, left (NCHW; inside the first 1/16 correlation)")
            rec.add("cross_att_right_0", f1.reshape(n, hh, ww, c).permute(0, 3, 1, 2),
                    "first cross-attention output, right (NCHW)")
        state["cross"] += 1

    def upd_hook(mod, inp, out):
        i = state["upd"]
        state["upd"] += 1
        # calls go 1/16 (iters//2), 1/8 (iters//2), 1/4 (iters) for the one-pass case
        first = {0: "16", ITERS // 2: "8", ITERS: "4"}
        if i in first:
            t = first[i]
            net, mask, delta = out
            rec.add(f"upd{t}_net_0", net, f"first update block at 1/{t}: new hidden state")
            rec.add(f"upd{t}_mask_0", mask, f"first update block at 1/{t}: 0.25*mask (144 ch = 9 x 4 x 4)")
            rec.add(f"upd{t}_delta_0", delta, f"first update block at 1/{t}: delta_flow")

    hooks = [
        model.fnet.register_forward_hook(fnet_hook),
        model.conv_offset_8.register_forward_hook(conv_off_hook("8")),
        model.conv_offset_16.register_forward_hook(conv_off_hook("16")),
        model.cross_att_fn.register_forward_hook(cross_hook),
        model.update_block.register_forward_hook(upd_hook),
    ]

    def uninstall():
        for hk in hooks:
            hk.remove()
        cre.AGCL = orig_agcl
        cre.PositionEncodingSine = orig_pe

    return uninstall


def write_debug(model, left, right, debug_dir, onepass_ref):
    os.makedirs(debug_dir, exist_ok=True)
    rec = Recorder()
    rec.add("left", left, "left input image (0..255)")
    rec.add("right", right, "right input image (0..255)")
    uninstall = install_debug_hooks(model, rec)
    try:
        model.eval()
        model.test_mode = False  # return every flow_up
        with torch.no_grad():
            preds = model(left, right, iters=ITERS)
    finally:
        uninstall()
    labels = ["1/16"] * (ITERS // 2) + ["1/8"] * (ITERS // 2) + ["1/4"] * ITERS
    for i, (p, lab) in enumerate(zip(preds, labels)):
        rec.add(f"flow_up_{i:02d}", p, f"prediction {i} (stage {lab}), as the port returns it")
    diff = float((preds[-1] - onepass_ref).abs().max())
    lines = [f"# Intermediates of the one-pass case (eval, iters={ITERS}, {H}x{W} formula inputs and weights).",
             f"# The last flow_up equals onepass_iters4.npy (max |diff| {diff:g}).",
             "# file  shape  description"]
    for name, a, desc in rec.items:
        np.save(os.path.join(debug_dir, name + ".npy"), a)
        lines.append(f"{name}.npy  {'x'.join(map(str, a.shape))}  {desc}")
    with open(os.path.join(debug_dir, "README.txt"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    print(f"debug: {len(rec.items)} arrays in {debug_dir} (last flow_up vs one-pass: max |diff| {diff:g})")


# ----------------------------------------------------------------------------------------------------------
def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--port", required=True, help="checkout of ibaiGorordo/CREStereo-Pytorch (holds nets/)")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                                  "..", "tests", "models", "fixtures"))
    ap.add_argument("--debug-dir", default=None, help="also write one-pass intermediates here (not committed)")
    ap.add_argument("--port-commit", default=None, help="commit hash for the manifest (else git / PORT/COMMIT)")
    args = ap.parse_args()

    torch.set_num_threads(max(1, torch.get_num_threads()))
    nets = load_port(args.port)
    commit = port_commit(args.port, args.port_commit)
    model = build_model(nets)
    listing = set_formula_weights(model)
    ok, total = check_state_dict(listing)
    if not ok:
        print(f"warning: state_dict has {len(listing)} tensors / {total} parameters, "
              f"expected {EXPECTED_TENSORS} / {EXPECTED_PARAMS}", file=sys.stderr)

    out = os.path.abspath(args.out)
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, "crestereo_state_dict.txt"), "w") as fh:
        fh.write(f"# CREStereo (PyTorch port) state_dict: {len(listing)} tensors, {total:,} parameters\n")
        for name, shape in listing:
            fh.write(f"{name} ({', '.join(map(str, shape))})\n")

    left, right = images()
    results = []  # (file, case, array)
    with torch.no_grad():
        model.eval()
        model.test_mode = True
        onepass = model(left, right, iters=ITERS)
        results.append(("onepass_iters4.npy", f"eval one pass, iters={ITERS}, no flow_init", onepass))
        hl, hr = half_pair(left, right)
        pass1 = model(hl, hr, iters=ITERS)
        pass2 = model(left, right, iters=ITERS, flow_init=pass1)
        results.append(("twopass_pass1.npy",
                        f"eval pass 1 of two: half pair ({H // 2}x{W // 2}, bilinear align_corners=True), "
                        f"iters={ITERS}", pass1))
        results.append(("twopass_iters4.npy",
                        f"eval pass 2 of two: full pair, iters={ITERS}, flow_init=twopass_pass1", pass2))
    model.train()
    model.test_mode = False
    preds = model(left, right, iters=TRAIN_ITERS)
    stages = ["1/16"] * (TRAIN_ITERS // 2) + ["1/8"] * (TRAIN_ITERS // 2) + ["1/4"] * TRAIN_ITERS
    assert len(preds) == len(stages), f"train mode returned {len(preds)} predictions, expected {len(stages)}"
    for i, (p, st) in enumerate(zip(preds, stages)):
        results.append((f"train_iters2_{i}.npy",
                        f"train mode, iters={TRAIN_ITERS}, prediction {i} of {len(preds)} (stage {st})", p))

    lines = [f"# CREStereo parity fixtures from the public PyTorch port ibaiGorordo/CREStereo-Pytorch",
             f"# port commit: {commit}",
             f"# torch {torch.__version__}, CPU float32; weights and inputs from the formulas in "
             f"scripts/crestereo_fixtures.py",
             f"# inputs: left/right {H}x{W}, sum(left) = {float(left.double().sum()):.0f}, "
             f"sum(right) = {float(right.double().sum()):.0f}",
             f"# state_dict: {len(listing)} tensors, {total:,} parameters (crestereo_state_dict.txt)",
             "# file | case | shape | sum | max|v|"]
    for fname, case, t in results:
        a = np.ascontiguousarray(t.detach().numpy().astype(np.float32))
        np.save(os.path.join(out, fname), a)
        lines.append(f"{fname} | {case} | {'x'.join(map(str, a.shape))} | {float(a.astype(np.float64).sum()):.6e}"
                     f" | {float(np.abs(a).max()):.6e}")
    with open(os.path.join(out, "manifest.txt"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    print("\n".join(lines))

    if args.debug_dir:
        model.eval()
        write_debug(model, left, right, args.debug_dir, onepass)


if __name__ == "__main__":
    main()
