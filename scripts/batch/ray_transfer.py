#!/usr/bin/env python3
"""Stylise a motion library with Ray: one Ray task per shard, each running
`gpu-style transfer --shard i/n`, then the shards' manifests merged.

    python3 scripts/batch/ray_transfer.py --content takes/ --style styles/ -o out/ --shards 8 \
        [--address auto] [--gpu-style target/release/gpu-style] [-- extra transfer options]

Without --address it starts a local Ray cluster on this machine (--workers CPUs). Each task
runs the CLI as a subprocess, so a task that fails or is killed costs only its shard: rerun
the script and the finished pairs are skipped (outputs are written atomically, and each shard
keeps its own manifest). Needs `pip install ray`.
"""
import argparse
import os
import subprocess
import sys
import time

import ray


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--content", action="append", required=True, help="clip, folder, glob or @list (repeatable)")
    p.add_argument("--style", action="append", required=True, help="clip, folder, glob or @list (repeatable)")
    p.add_argument("-o", "--out", required=True, help="output folder (shared by every shard)")
    p.add_argument("--shards", type=int, default=4)
    p.add_argument("--address", default=None, help="an existing Ray cluster (default: start a local one)")
    p.add_argument("--workers", type=int, default=os.cpu_count(), help="CPUs of the local cluster")
    p.add_argument("--cpus-per-shard", type=float, default=1.0)
    p.add_argument("--gpu-style", default=os.path.join(os.path.dirname(__file__), "..", "..", "target", "release", "gpu-style"))
    p.add_argument("extra", nargs="*", help="further `gpu-style transfer` options, after --")
    a = p.parse_args()
    exe = os.path.abspath(a.gpu_style)
    out = os.path.abspath(a.out)
    cwd = os.getcwd()

    if a.address:
        ray.init(address=a.address)
    else:
        ray.init(num_cpus=a.workers, include_dashboard=False)

    @ray.remote(num_cpus=a.cpus_per_shard)
    def shard(i):
        cmd = [exe, "transfer", "-o", out, "--shard", f"{i}/{a.shards}"]
        for c in a.content:
            cmd += ["--content", c]
        for s in a.style:
            cmd += ["--style", s]
        cmd += a.extra
        env = dict(os.environ)
        # one lavapipe thread per CPU the task holds, so side-by-side shards do not oversubscribe
        env.setdefault("LP_NUM_THREADS", str(max(1, int(a.cpus_per_shard))))
        t = time.time()
        r = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True)
        return i, r.returncode, time.time() - t, r.stdout[-2000:], r.stderr[-2000:]

    started = time.time()
    results = ray.get([shard.remote(i) for i in range(a.shards)])
    failed = 0
    for i, rc, seconds, stdout, stderr in sorted(results):
        summary = [l for l in stdout.splitlines() if l.startswith("shard ")]
        last = summary[-1] if summary else (stdout.strip().splitlines() or [""])[-1]
        print(f"shard {i}/{a.shards}: exit {rc} in {seconds:.1f} s: {last}")
        if rc != 0:
            failed += 1
            print(stderr.strip(), file=sys.stderr)
    manifests = [os.path.join(out, f"manifest.shard-{i}-of-{a.shards}.jsonl") for i in range(a.shards)]
    merged = os.path.join(out, "manifest.jsonl")
    r = subprocess.run([exe, "manifest", "merge", *[m for m in manifests if os.path.exists(m)], "-o", merged], capture_output=True, text=True)
    print(r.stdout.strip() or r.stderr.strip())
    print(f"{a.shards} shards in {time.time() - started:.1f} s, {failed} failed")
    ray.shutdown()
    sys.exit(1 if failed or r.returncode else 0)


if __name__ == "__main__":
    main()
