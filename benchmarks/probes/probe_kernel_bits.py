"""Probe: do PyTorch's CPU kernels give the same training bits whatever vector width they run at?

    .venv/bin/python benchmarks/probes/probe_kernel_bits.py

Trains one small MLP (the trunk's shape: 34 -> 256 -> 256 -> 8, Adam, 200 steps of 256
samples, one thread, fixed seeds) in a fresh process for each setting below, and prints the
final loss and a hash of the weights. The settings are what PyTorch and MKL choose by the
CPU: ATen's kernels at the machine's own capability or at ``default`` (no vector
instructions), and MKL's code path as chosen, pinned to AVX2, or ``COMPATIBLE`` (MKL's
conditional numerical reproducibility). Two settings that print the same hash computed the
same bits. The machine's CPU and capability are printed first (findings-skill.md, sec. 16).

The finding it backs: docs/findings-skill.md, section 16.
"""
from __future__ import annotations

import hashlib
import os
import subprocess
import sys

SETTINGS: tuple[dict[str, str], ...] = ({}, {"ATEN_CPU_CAPABILITY": "default"}, {"MKL_CBWR": "AVX2"},
                                        {"MKL_CBWR": "COMPATIBLE"})


def train() -> str:
    import torch

    torch.manual_seed(0)
    torch.set_num_threads(1)
    x, y = torch.randn(4096, 34), torch.randn(4096, 8)
    net = torch.nn.Sequential(torch.nn.Linear(34, 256), torch.nn.ReLU(), torch.nn.Linear(256, 256), torch.nn.ReLU(),
                              torch.nn.Linear(256, 8))
    opt = torch.optim.Adam(net.parameters(), 1e-3)
    loss = torch.zeros(())
    for _ in range(200):
        idx = torch.randint(0, 4096, (256,))
        loss = ((net(x[idx]) - y[idx]) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    digest = hashlib.sha256(b"".join(p.detach().numpy().tobytes() for p in net.parameters())).hexdigest()
    return f"loss {loss.item():.10f}, weights sha256 {digest[:12]}"


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--train":
        print(train())
        return
    from forgeplus_eval.provenance import machine

    facts = machine()
    print(f"cpu {facts['cpu']}, torch {facts['torch']}, ATen capability {facts['torch_cpu_capability']}")
    for setting in SETTINGS:
        env = {k: v for k, v in os.environ.items() if k not in ("ATEN_CPU_CAPABILITY", "MKL_CBWR")} | setting
        out = subprocess.run([sys.executable, __file__, "--train"], env=env, capture_output=True, text=True, check=True)
        label = ", ".join(f"{k}={v}" for k, v in setting.items()) or "as chosen"
        print(f"{label:28s} {out.stdout.strip()}", flush=True)


if __name__ == "__main__":
    main()
