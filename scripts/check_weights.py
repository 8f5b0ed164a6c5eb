#!/usr/bin/env python3
"""Check that a WM encoder exported by the Rust code computes the same thing in PyTorch.

Usage: check_weights.py DIR --frames N
DIR holds weights.safetensors (from Models::weights_to_bytes), input.bin (u8 frames [N,H,W,3]) and
output.bin (f32 [N, top_dim + latent_dim]: the Rust encoder's top conv layer and latent). Exits 1 if
max |diff| > 1e-4."""

import argparse
import json
import os
import sys

import numpy as np
import torch
from safetensors import safe_open
from safetensors.torch import load_file

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from playroom_torch import Encoder  # noqa: E402


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("dir")
    parser.add_argument("--frames", type=int, required=True)
    parser.add_argument("--tolerance", type=float, default=1e-4)
    args = parser.parse_args()
    path = os.path.join(args.dir, "weights.safetensors")
    with safe_open(path, framework="pt") as f:
        meta = f.metadata()
    arch = json.loads(meta["architecture"])
    H, W = arch["image_height"], arch["image_width"]
    enc = Encoder(arch["encoder_channels"], arch["latent_dim"], H, W)
    prefix = "wm.encoder."
    state = {k[len(prefix):]: v for k, v in load_file(path).items() if k.startswith(prefix)}
    enc.load_state_dict(state, strict=True)
    frames = np.fromfile(os.path.join(args.dir, "input.bin"), dtype=np.uint8).reshape(args.frames, H, W, 3)
    expected = np.fromfile(os.path.join(args.dir, "output.bin"), dtype="<f4").reshape(args.frames, -1)
    with torch.no_grad():
        top, latent = enc(torch.from_numpy(frames))
    got = torch.cat([top, latent], 1).numpy()
    diff = float(np.abs(got - expected).max())
    print(f"variant {meta['variant']}, profile {meta['profile']}, {len(state)} encoder tensors, "
          f"output {got.shape}: max |diff| = {diff:.3g}")
    sys.exit(0 if diff <= args.tolerance else 1)


if __name__ == "__main__":
    main()
