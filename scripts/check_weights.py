#!/usr/bin/env python3
"""Check that a WM encoder exported by the Rust code computes the same thing in PyTorch.

Usage: check_weights.py DIR --frames N
DIR holds weights.safetensors (from Models::weights_to_bytes), input.bin (u8 frames [N,H,W,3]) and
output.bin (f32 [N, top_dim + latent_dim]: the Rust encoder's top conv layer and latent). Exits 1 if
max |diff| > 1e-4.

If DIR also holds batch.json (B, the loss bins and the Rust batch-mean losses) with batch_frames.bin
(u8 [B,3,H,W,3]), batch_actions.bin, batch_masked.bin (f32 [B,2,A]) and batch_losses.bin (f32 [B,T]),
the whole file is loaded (strictly, every name and shape) into playroom.networks' Models and
the learner's three losses are compared too; and if it holds after_steps.safetensors (the Rust weights
after batch["steps"] updates on that batch), the same updates (element-wise clip, torch.optim.Adam) are
taken in PyTorch and every parameter compared."""

import argparse
import json
import os
import sys

import numpy as np
import torch
from safetensors import safe_open
from safetensors.torch import load_file

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from playroom_torch import Encoder, Models  # noqa: E402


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
    frames_in = 3 if arch.get("id_fusion", "late") == "early" else 1
    enc = Encoder(arch["encoder_channels"], arch["latent_dim"], H, W, arch.get("max_pools"), frames_in)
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
    ok = diff <= args.tolerance
    batch_path = os.path.join(args.dir, "batch.json")
    if os.path.exists(batch_path):
        ok = check_losses(args, path, meta, arch, batch_path) and ok
    sys.exit(0 if ok else 1)


def check_losses(args, path, meta, arch, batch_path):
    with open(batch_path) as f:
        batch = json.load(f)
    B, H, W, A, T = batch["batch"], arch["image_height"], arch["image_width"], arch["action_dim"], arch["horizon"]
    models = Models(arch, latent_future=meta["variant"] == "LF-SP")
    models.load_state_dict(load_file(path), strict=True)

    def read(name, dtype, shape):
        return torch.from_numpy(np.fromfile(os.path.join(args.dir, name), dtype=dtype).reshape(shape))

    frames = read("batch_frames.bin", np.uint8, (B, 3, H, W, 3))
    actions = read("batch_actions.bin", "<f4", (B, 2, A))
    masked = read("batch_masked.bin", "<f4", (B, 2, A))
    recorded = read("batch_losses.bin", "<f4", (B, T))
    with torch.no_grad():
        l_id, l_lf, l_sm = models.losses(frames, actions, masked, recorded, batch["bins"], meta["variant"].startswith("IDRW"))
    ok = True
    for name, ours in [("id", l_id), ("lf", l_lf), ("sm", l_sm)]:
        rust = batch.get(name)
        if rust is None and ours is None:
            continue
        d = abs(float(ours) - rust)
        print(f"L_{name}: PyTorch {float(ours):.6f}, Rust {rust:.6f}, |diff| = {d:.3g}")
        ok = ok and d <= args.tolerance
    after = os.path.join(args.dir, "after_steps.safetensors")
    if os.path.exists(after):
        frozen = meta["variant"].startswith("IDRW")
        params = [p for n, p in models.named_parameters() if not (frozen and n.startswith("wm.encoder."))]
        opt = torch.optim.Adam(params, lr=batch["lr"])
        for _ in range(batch["steps"]):
            opt.zero_grad()
            l_id, l_lf, l_sm = models.losses(frames, actions, masked, recorded, batch["bins"], frozen)
            (l_id + l_sm + (l_lf if l_lf is not None else 0)).backward()
            for p in params:
                if p.grad is not None:
                    p.grad.clamp_(-batch["clip"], batch["clip"])
            opt.step()
        rust = load_file(after)
        worst = max((float((p.detach() - rust[n]).abs().max()), n) for n, p in models.named_parameters())
        initial = load_file(path)
        moved = max(float((rust[n] - initial[n]).abs().max()) for n in rust)
        print(f"after {batch['steps']} updates: max |diff| = {worst[0]:.3g} (at {worst[1]}); parameters moved up to {moved:.3g}")
        ok = ok and worst[0] <= 1e-6
    return ok


if __name__ == "__main__":
    main()
