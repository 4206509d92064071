#!/usr/bin/env python3
"""PyTorch side of `gpu-style bench`: the same networks at the same shapes, batch and optimiser.

Given a safetensors file written by gpu-style (f_δ weights, named as our layers name them, plus an
input and our output), it
  1. rebuilds f_δ in PyTorch, loads the weights and checks that its forward output matches ours
     (a second, independent correctness check);
  2. times a training step (forward, BCE, backward, AdamW lr 1e-4 wd 1e-2) at the given shape;
  3. times f32 matmuls.
It prints one JSON object. Run through `gpu-style bench`, which installs nothing itself; see
bench/setup.sh for the venv.
"""
import argparse
import json
import time

import torch
from safetensors.torch import load_file


class ContactNet(torch.nn.Module):
    """f_δ as in src/models/contact_net.rs: first conv, residual convs h + ReLU(conv(h)), last conv."""

    def __init__(self, kernels, hidden=32):
        super().__init__()
        conv = lambda cin, cout, k: torch.nn.Conv1d(cin, cout, k, padding=k // 2, padding_mode="reflect" if k > 1 else "zeros")
        self.first = conv(3, hidden, kernels[0])
        self.residual = torch.nn.ModuleList([conv(hidden, hidden, k) for k in kernels[1:-1]])
        self.last = conv(hidden, 2, kernels[-1])

    def forward(self, h):
        h = torch.relu(self.first(h))
        for r in self.residual:
            h = h + torch.relu(r(h))
        return torch.nn.functional.hardsigmoid(self.last(h))


def load_ours(net, tensors):
    state = {}
    for name in net.state_dict():
        ours = name.replace("residual.", "residual")  # residual.0.weight → residual0.weight
        state[name] = tensors[ours]
    net.load_state_dict(state)


def seconds_per_call(fn, min_secs=1.0, max_iters=200):
    fn()
    start = time.perf_counter()
    n = 0
    while n < max_iters:
        fn()
        n += 1
        if time.perf_counter() - start >= min_secs:
            break
    return (time.perf_counter() - start) / n


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--weights", required=True)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--budget", type=float, default=1.0)
    args = ap.parse_args()

    tensors = load_file(args.weights)
    net = ContactNet([11, 5, 5, 5, 1])
    load_ours(net, tensors)
    with torch.no_grad():
        out = net(tensors["input.hip"])
    max_diff = (out - tensors["output.contacts"]).abs().max().item()

    x = torch.randn(args.batch, 3, args.frames)
    y = (torch.rand(args.batch, 2, args.frames) > 0.5).float()
    opt = torch.optim.AdamW(net.parameters(), lr=1e-4, weight_decay=1e-2)
    loss_fn = torch.nn.BCELoss()

    def step():
        opt.zero_grad(set_to_none=False)
        loss = loss_fn(net(x), y)
        loss.backward()
        opt.step()

    train_ms = seconds_per_call(step, args.budget) * 1e3

    def infer(frames):
        h = torch.randn(1, 3, frames)
        def f():
            with torch.no_grad():
                net(h).numpy()
        return seconds_per_call(f, args.budget / 2) * 1e3

    matmul = {}
    for n in (256, 512, 1024):
        a, b = torch.randn(n, n), torch.randn(n, n)
        s = seconds_per_call(lambda: torch.mm(a, b), args.budget / 2)
        matmul[str(n)] = 2 * n**3 / s / 1e9

    print(json.dumps({
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "forward_max_abs_diff": max_diff,
        "contact_train_step_ms": train_ms,
        "contact_inference_ms_60": infer(60),
        "contact_inference_ms_300": infer(300),
        "matmul_gflops": matmul,
    }))


if __name__ == "__main__":
    main()
