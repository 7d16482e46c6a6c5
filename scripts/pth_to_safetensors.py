#!/usr/bin/env python3
"""Convert a PyTorch CREStereo checkpoint (.pth) to .safetensors, written by hand (needs only torch).

Usage:
    python3 scripts/pth_to_safetensors.py IN.pth OUT.safetensors [--dtype f32|f16|bf16]

The authors' released weights: the public PyTorch port ibaiGorordo/CREStereo-Pytorch links (in its README)
crestereo_eth3d.pth, converted by its convert_weights.py from the official MegEngine crestereo_eth3d.mge.
Download that file yourself (it is a Google Drive link), then
    python3 scripts/pth_to_safetensors.py crestereo_eth3d.pth crestereo_eth3d.safetensors
    python3 scripts/pth_to_safetensors.py crestereo_eth3d.pth crestereo_eth3d_f16.safetensors --dtype f16
The names and shapes are the port's model.state_dict() (94 tensors, 5,432,948 parameters; listed in
tests/models/fixtures/crestereo_state_dict.txt).

What it does:
  * torch.load(IN, map_location='cpu'); the checkpoint may be a plain state_dict or a dict holding it under
    'state_dict' or 'model';
  * strips a leading 'module.' (DataParallel) from names;
  * squeezes MegEngine-style biases of shape (1, C, 1, 1) (names ending in '.bias') to (C,);
  * floating tensors are cast to --dtype (default f32); integer / bool tensors keep their dtype;
  * writes the safetensors layout: 8-byte little-endian header length, a JSON header
    {"__metadata__": {"format": "pt"}, name: {"dtype", "shape", "data_offsets": [begin, end]}, ...} with names in file order
    (the checkpoint's order), padded with spaces to a multiple of 8, then the raw little-endian data;
  * writes OUT + '.tmp' and renames it onto OUT (os.replace), so OUT is never half-written.
It prints the tensor count and parameter total and warns (still writing) when they are not 94 / 5,432,948.
"""
import argparse
import json
import os
import sys
from collections import OrderedDict

import torch

EXPECTED_TENSORS = 94
EXPECTED_PARAMS = 5432948

DTYPES = {"f32": torch.float32, "f16": torch.float16, "bf16": torch.bfloat16}
ST_NAME = {
    torch.float32: "F32", torch.float16: "F16", torch.bfloat16: "BF16", torch.float64: "F64",
    torch.int64: "I64", torch.int32: "I32", torch.int16: "I16", torch.int8: "I8", torch.uint8: "U8",
    torch.bool: "BOOL",
}


def fail(msg):
    print(f"error: {msg}", file=sys.stderr)
    sys.exit(1)


def load_state_dict(path):
    if not os.path.isfile(path):
        fail(f"{path}: no such file")
    try:
        ckpt = torch.load(path, map_location="cpu")
    except Exception as e:  # noqa: BLE001 - any unpickling / zip error
        fail(f"{path}: cannot be read as a PyTorch checkpoint ({type(e).__name__}: {e})")
    if isinstance(ckpt, torch.nn.Module):
        ckpt = ckpt.state_dict()
    if not isinstance(ckpt, dict):
        fail(f"{path}: holds a {type(ckpt).__name__}, expected a state_dict (a dict of tensors)")
    for key in ("state_dict", "model"):
        if key in ckpt and isinstance(ckpt[key], dict):
            ckpt = ckpt[key]
            break
    return ckpt


def prepare(sd, dtype):
    out = OrderedDict()
    for name, t in sd.items():
        if not isinstance(name, str):
            fail(f"entry {name!r}: the name is a {type(name).__name__}, not a string")
        if not isinstance(t, torch.Tensor):
            fail(f"entry '{name}' is a {type(t).__name__}, not a tensor (is this a state_dict?)")
        if name.startswith("module."):
            name = name[len("module."):]
        if name.endswith(".bias") and t.dim() == 4 and t.shape[0] == 1 and t.shape[2] == 1 and t.shape[3] == 1:
            t = t.reshape(t.shape[1])
        t = t.detach().cpu()
        if t.is_floating_point():
            t = t.to(dtype)
        if t.dtype not in ST_NAME:
            fail(f"entry '{name}' has dtype {t.dtype}, which this converter does not write")
        if name in out:
            fail(f"two entries are named '{name}' after stripping 'module.'")
        out[name] = t.contiguous()
    return out


def tensor_bytes(t):
    if t.dtype == torch.bfloat16:
        a = t.view(torch.int16).numpy()
    else:
        a = t.numpy()
    return a.astype(a.dtype.newbyteorder("<"), copy=False).tobytes()


def write_safetensors(tensors, path):
    header = OrderedDict()
    header["__metadata__"] = {"format": "pt"}  # first, as the reference implementation writes it
    blobs = []
    offset = 0
    for name, t in tensors.items():
        b = tensor_bytes(t)
        header[name] = {"dtype": ST_NAME[t.dtype], "shape": list(t.shape), "data_offsets": [offset, offset + len(b)]}
        blobs.append(b)
        offset += len(b)
    hjson = json.dumps(header, separators=(",", ":")).encode("utf-8")
    hjson += b" " * ((8 - len(hjson) % 8) % 8)
    tmp = path + ".tmp"
    with open(tmp, "wb") as fh:
        fh.write(len(hjson).to_bytes(8, "little"))
        fh.write(hjson)
        for b in blobs:
            fh.write(b)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    return 8 + len(hjson) + offset


def main():
    ap = argparse.ArgumentParser(description="Convert a PyTorch CREStereo checkpoint to safetensors.")
    ap.add_argument("input", help="checkpoint .pth")
    ap.add_argument("output", help="output .safetensors")
    ap.add_argument("--dtype", choices=sorted(DTYPES), default="f32", help="dtype of floating tensors")
    args = ap.parse_args()

    tensors = prepare(load_state_dict(args.input), DTYPES[args.dtype])
    count = len(tensors)
    total = sum(t.numel() for t in tensors.values())
    size = write_safetensors(tensors, args.output)
    print(f"{args.output}: {count} tensors, {total:,} parameters, {args.dtype}, {size:,} bytes")
    if count != EXPECTED_TENSORS or total != EXPECTED_PARAMS:
        print(f"warning: CREStereo has {EXPECTED_TENSORS} tensors / {EXPECTED_PARAMS:,} parameters; "
              f"this checkpoint has {count} / {total:,} (written anyway)", file=sys.stderr)


if __name__ == "__main__":
    main()
