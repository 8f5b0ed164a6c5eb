#!/usr/bin/env python3
"""One learner update (L_ID + L_LF + L_Λ, element-wise clip, Adam) in PyTorch on the network of
shared/model/src/, for comparison with the Rust learner (shared/model/examples/bench_models.rs runs this).

Usage: bench_pytorch.py --arch JSON --variant ID-SP --bins 0.28 --batch 32 --threads 1 --iters 5 [--channels-last]
Prints `ms_per_update=<median>`."""

import argparse
import json
import os
import statistics
import sys
import time

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from playroom_torch import Models  # noqa: E402


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--arch", required=True, help="the `architecture` JSON of a Rust weights header")
    p.add_argument("--variant", default="ID-SP")
    p.add_argument("--bins", default="0.28", help="comma-separated loss bins C")
    p.add_argument("--batch", type=int, default=32)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--iters", type=int, default=5)
    p.add_argument("--warmup", type=int, default=1)
    p.add_argument("--lr", type=float, default=1e-4)
    p.add_argument("--clip", type=float, default=1.0)
    p.add_argument("--channels-last", action="store_true", help="lay the encoders' activations out channels-last, as ours do")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    arch = json.loads(args.arch)
    bins = [float(b) for b in args.bins.split(",") if b]
    frozen = args.variant.startswith("IDRW")
    models = Models(arch, latent_future=args.variant == "LF-SP")
    models.wm.encoder.channels_last = models.sm.encoder.channels_last = args.channels_last
    params = [p for n, p in models.named_parameters() if not (frozen and n.startswith("wm.encoder."))]
    opt = torch.optim.Adam(params, lr=args.lr)
    B, H, W, A, T = args.batch, arch["image_height"], arch["image_width"], arch["action_dim"], arch["horizon"]
    frames = torch.randint(0, 256, (B, 3, H, W, 3), dtype=torch.uint8)
    actions = torch.rand(B, 2, A) * 2 - 1
    masked = actions * (torch.rand(B, 2, A) > 0.33).float()
    recorded = torch.rand(B, T) * 0.6

    def update():
        opt.zero_grad()
        l_id, l_lf, l_sm = models.losses(frames, actions, masked, recorded, bins, frozen)
        total = l_id + l_sm + (l_lf if l_lf is not None else 0)
        total.backward()
        for q in params:
            if q.grad is not None:
                q.grad.clamp_(-args.clip, args.clip)
        opt.step()
        return l_id.item(), l_sm.item()

    for _ in range(args.warmup):
        update()
    times = []
    for _ in range(args.iters):
        t0 = time.perf_counter()
        update()
        times.append((time.perf_counter() - t0) * 1e3)
    print(f"ms_per_update={statistics.median(times):.3f} threads={torch.get_num_threads()} torch={torch.__version__}")


if __name__ == "__main__":
    main()
