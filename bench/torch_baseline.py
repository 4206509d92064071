#!/usr/bin/env python3
"""PyTorch side of `gpu-style bench`: the same networks at the same shapes, batch and optimiser.

Given safetensors files written by gpu-style (weights named as our layers name them, plus inputs
and our outputs), it
  1. rebuilds f_δ in PyTorch, loads the weights and checks that its forward output matches ours
     (a second, independent correctness check);
  2. times a training step (forward, BCE, backward, AdamW lr 1e-4 wd 1e-2) at the given shape;
  3. with --manifold-weights, does the same for the CVAE manifold (src/models/manifold.rs): checks
     μ, logσ², the decode of μ and its joint positions through FK against ours, and times a
     training step with the same losses (SmoothL1 + 1e-4·KL + the joint-position, joint-velocity
     and foot-contact terms) and a decode;
  4. times f32 matmuls.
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


class Attention(torch.nn.Module):
    """src/nn/attention.rs: q, k, v, out projections; softmax(QKᵀ/√dh)·V per head."""

    def __init__(self, d, heads):
        super().__init__()
        self.heads = heads
        self.q, self.k, self.v, self.out = (torch.nn.Linear(d, d) for _ in range(4))

    def forward(self, xq, xkv):
        b, tq, d = xq.shape
        split = lambda x: x.view(b, x.shape[1], self.heads, d // self.heads).transpose(1, 2)
        o = torch.nn.functional.scaled_dot_product_attention(split(self.q(xq)), split(self.k(xkv)), split(self.v(xkv)))
        return self.out(o.transpose(1, 2).reshape(b, tq, d))


class Block(torch.nn.Module):
    """src/nn/transformer.rs: post-norm, x ← LN(x + sublayer(x)) for attention and the GELU feed-forward."""

    def __init__(self, d, heads, ff, self_attention, cross_attention):
        super().__init__()
        if self_attention:
            self.self_attn, self.self_attn_norm = Attention(d, heads), torch.nn.LayerNorm(d)
        if cross_attention:
            self.cross_attn, self.cross_attn_norm = Attention(d, heads), torch.nn.LayerNorm(d)
        self.ff_in, self.ff_out, self.ff_norm = torch.nn.Linear(d, ff), torch.nn.Linear(ff, d), torch.nn.LayerNorm(d)

    def forward(self, h, memory=None):
        if hasattr(self, "self_attn"):
            h = self.self_attn_norm(h + self.self_attn(h, h))
        if hasattr(self, "cross_attn"):
            h = self.cross_attn_norm(h + self.cross_attn(h, memory))
        return self.ff_norm(h + self.ff_out(torch.nn.functional.gelu(self.ff_in(h))))


class SkipTransformer(torch.nn.Module):
    """MLD's: n input blocks, a middle one, n output blocks each after Linear(concat(x, skip)), final LN."""

    def __init__(self, layers, d, heads, ff, self_attention, cross_attention):
        super().__init__()
        n = layers // 2
        block = lambda: Block(d, heads, ff, self_attention, cross_attention)
        self.ins = torch.nn.ModuleList([block() for _ in range(n)])
        self.mid = block()
        self.skips = torch.nn.ModuleList([torch.nn.Linear(2 * d, d) for _ in range(n)])
        self.outs = torch.nn.ModuleList([block() for _ in range(n)])
        self.final_norm = torch.nn.LayerNorm(d)

    def forward(self, h, memory=None):
        skips = []
        for blk in self.ins:
            h = blk(h, memory)
            skips.append(h)
        h = self.mid(h, memory)
        for lin, blk in zip(self.skips, self.outs):
            h = blk(lin(torch.cat([h, skips.pop()], dim=-1)), memory)
        return self.final_norm(h)


class Manifold(torch.nn.Module):
    """The global-latent CVAE of src/models/manifold.rs (its `small` preset)."""

    def __init__(self, features, frames, d, layers, heads, ff, latent_tokens):
        super().__init__()
        self.nz = latent_tokens
        self.enc_in = torch.nn.Linear(features, d)
        self.enc_tokens = torch.nn.Parameter(torch.zeros(2 * latent_tokens, d))
        self.enc_pos = torch.nn.ParameterDict({"table": torch.nn.Parameter(torch.zeros(2 * latent_tokens + frames, d))})
        self.encoder = SkipTransformer(layers, d, heads, ff, True, False)
        self.dec_in = torch.nn.Linear(3, d)
        self.dec_pos = torch.nn.ParameterDict({"table": torch.nn.Parameter(torch.zeros(frames, d))})
        self.decoder = SkipTransformer(layers, d, heads, ff, False, True)
        self.dec_out = torch.nn.Linear(d, features)

    def encode(self, motion):
        b = motion.shape[0]
        seq = torch.cat([self.enc_tokens.expand(b, -1, -1), self.enc_in(motion)], dim=1) + self.enc_pos["table"]
        h = self.encoder(seq)
        return h[:, : self.nz], h[:, self.nz : 2 * self.nz]

    def decode(self, hip, z):
        return self.dec_out(self.decoder(self.dec_in(hip) + self.dec_pos["table"], z))


def fk_positions(features, rig, std, mean):
    """The FK op of src/backend/ops/kinematics.rs: joint positions [N, J, 3] in the root frame."""
    j = rig.shape[0]
    x = (features.reshape(-1, 12 * j) * std + mean).view(-1, j, 12)
    a1, a2 = x[:, :, 6:9], x[:, :, 9:12]
    b1 = a1 / a1.norm(dim=-1, keepdim=True)
    u2 = a2 - b1 * (b1 * a2).sum(-1, keepdim=True)
    b2 = u2 / u2.norm(dim=-1, keepdim=True)
    local = torch.stack([b1, b2, torch.cross(b1, b2, dim=-1)], dim=-1)  # columns b1, b2, b3
    g, p = [None] * j, [None] * j
    parents = rig[:, 0].long().tolist()  # one device read per call, not one per joint
    for i in range(j):
        q = parents[i]
        if q < 0:
            g[i], p[i] = local[:, i], x[:, i, 0:3]
        else:
            p[i] = p[q] + g[q] @ rig[i, 1:4]
            g[i] = g[q] @ local[:, i]
    return torch.stack(p, dim=1)


def load_named(module, tensors, rename):
    module.load_state_dict({name: tensors[rename(name)] for name in module.state_dict()})


def manifold_names(name):
    # ours: encoder.in0.…, encoder.skip0.…, encoder.out0.…, enc_pos.table; LayerNorm weight/bias alike
    for ours, theirs in (("ins.", "in"), ("outs.", "out"), ("skips.", "skip")):
        name = name.replace("." + ours, "." + theirs)
    return name


def manifold_figures(path, batch, budget, device="cpu"):
    t = {k: v.to(device) for k, v in load_file(path).items()}
    meta = t["config.sizes"].long().tolist()  # features, frames, d, layers, heads, ff, latent_tokens
    features, frames = meta[0], meta[1]
    net = Manifold(*meta)
    load_named(net, t, manifold_names)
    net = net.to(device)
    rig, std, mean = t["rig.table"], t["norm.std"], t["norm.mean"]
    feet = t["rig.feet"].long().tolist()
    weights = t["config.weights"].tolist()  # kl, position, joint velocity, foot contact
    with torch.no_grad():
        mu, logvar = net.encode(t["input.motion"])
        y = net.decode(t["input.hip"], mu)
        pos = fk_positions(y, rig, std, mean)
    diffs = {k: (a - t["output." + k]).abs().max().item() for k, a in (("mu", mu), ("logvar", logvar), ("decoded", y), ("positions", pos))}

    j = rig.shape[0]
    rms = lambda first: std.view(j, 12)[:, first : first + 3].pow(2).mean().sqrt().item()
    s, s_v = rms(0), rms(3)
    x = torch.rand(batch, frames, features, device=device) * 2 - 1
    hip = torch.rand(batch, frames, 3, device=device) * 2 - 1
    # Eq. 2 on each foot joint's stored velocity and height, as PositionTerm::foot_contacts
    cm = x * std + mean
    mask = torch.zeros(batch, frames - 1, j, 3, device=device)
    for f in feet:
        v, height = cm[:, :-1, 12 * f + 3 : 12 * f + 6], cm[:, :-1, 12 * f + 1]
        mask[:, :, f, :] = ((v.pow(2).sum(-1) < 0.02) & (height < 10.0)).float().unsqueeze(-1)
    count = mask.sum().clamp(min=1)
    opt = torch.optim.AdamW(net.parameters(), lr=1e-4, weight_decay=1e-2)
    smooth_l1 = torch.nn.functional.smooth_l1_loss

    def step():
        opt.zero_grad(set_to_none=False)
        mu, logvar = net.encode(x)
        z = mu + torch.exp(0.5 * logvar) * torch.randn_like(mu)
        y = net.decode(hip, z)
        kl = (-0.5 * (1 + logvar - mu * mu - logvar.exp())).mean()
        p_hat, p = fk_positions(y, rig, std, mean).view(batch, frames, j, 3), fk_positions(x, rig, std, mean).view(batch, frames, j, 3)
        v_hat, v = p_hat[:, 1:] - p_hat[:, :-1], p[:, 1:] - p[:, :-1]
        foot = ((v_hat - v).pow(2) * mask).sum() / count
        loss = smooth_l1(y, x) + weights[0] * kl + weights[1] * smooth_l1(p_hat / s, p / s) + weights[2] * smooth_l1(v_hat / s_v, v / s_v) + weights[3] * foot
        loss.backward()
        opt.step()

    cuda = str(device).startswith("cuda")
    if cuda:
        torch.cuda.reset_peak_memory_stats()
    train_ms = seconds_per_call(step, budget, sync=cuda) * 1e3
    peak = torch.cuda.max_memory_allocated() / 2**20 if cuda else None

    def decode():
        with torch.no_grad():
            net.decode(t["input.hip"][:1], mu[:1]).cpu().numpy()

    return {"manifold_forward_max_abs_diff": diffs, "manifold_train_step_ms": train_ms, "manifold_decode_ms_64": seconds_per_call(decode, budget / 2, sync=cuda) * 1e3, "manifold_peak_mib": peak, "device": str(device)}


def load_ours(net, tensors):
    state = {}
    for name in net.state_dict():
        ours = name.replace("residual.", "residual")  # residual.0.weight → residual0.weight
        state[name] = tensors[ours]
    net.load_state_dict(state)


def seconds_per_call(fn, min_secs=1.0, max_iters=200, sync=False):
    # on CUDA, calls are queued: wait for the device before reading the clock
    wait = torch.cuda.synchronize if sync else (lambda: None)
    fn()
    wait()
    start = time.perf_counter()
    n = 0
    while n < max_iters:
        fn()
        n += 1
        if time.perf_counter() - start >= min_secs:
            break
    wait()
    return (time.perf_counter() - start) / n


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--weights")
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--budget", type=float, default=1.0)
    ap.add_argument("--manifold-weights")
    ap.add_argument("--manifold-batch", type=int, default=16)
    ap.add_argument("--manifold-only", action="store_true", help="only the manifold figures")
    ap.add_argument("--device", default="cpu", help="where the manifold figures run: cpu or cuda")
    args = ap.parse_args()
    if args.device.startswith("cuda") and not torch.cuda.is_available():
        raise SystemExit(f"--device {args.device}: this torch has no CUDA device")
    if args.manifold_only:
        if not args.manifold_weights:
            raise SystemExit("--manifold-only needs --manifold-weights")
        print(json.dumps({**manifold_figures(args.manifold_weights, args.manifold_batch, args.budget, args.device), "torch": torch.__version__, "threads": torch.get_num_threads()}))
        return
    if not args.weights:
        raise SystemExit("--weights is needed (or --manifold-only)")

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

    manifold = manifold_figures(args.manifold_weights, args.manifold_batch, args.budget) if args.manifold_weights else {}
    print(json.dumps({
        **manifold,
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
