"""CoCo training step time on the CPU: the paper's network, with each of torch's Adam kernels.

    python benchmarks/coco_training.py --hidden 10000 --classes 4832

One step is the paper's recipe (batch 20, cross-entropy, Adam lr 3e-4, weight decay 1e-5) on a
17 → hidden → classes MLP. The output layer has hidden × classes weights, so the optimizer update,
not the forward pass, dominates; the kernels compute the same update.
"""

from __future__ import annotations

import argparse
import os
import time

import torch


def step_times(hidden: int, classes: int, steps: int, **adam: bool) -> tuple[float, float]:
    """Median ms per whole step and per optimizer update."""
    torch.manual_seed(0)
    net = torch.nn.Sequential(
        torch.nn.Linear(17, hidden), torch.nn.ReLU(), torch.nn.Dropout(0.15), torch.nn.Linear(hidden, classes)
    )
    opt = torch.optim.Adam(net.parameters(), lr=3e-4, weight_decay=1e-5, **adam)
    loss_fn = torch.nn.CrossEntropyLoss()
    x, y = torch.randn(20, 17), torch.randint(0, classes, (20,))
    whole, update = [], []
    for i in range(steps + 3):  # 3 warm-up steps
        t0 = time.perf_counter()
        opt.zero_grad()
        loss_fn(net(x), y).backward()
        t1 = time.perf_counter()
        opt.step()
        t2 = time.perf_counter()
        if i >= 3:
            whole.append(t2 - t0)
            update.append(t2 - t1)
    whole.sort()
    update.sort()
    return whole[len(whole) // 2] * 1e3, update[len(update) // 2] * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--hidden", type=int, default=10_000)
    parser.add_argument("--classes", type=int, default=4832)
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    print(
        f"hidden {args.hidden}, {args.classes} classes, batch 20, {args.threads} threads, "
        f"load average {os.getloadavg()[0]:.2f}, torch {torch.__version__}"
    )
    print("| Adam kernel | median ms per step | of which the update |\n|---|---|---|")
    for name, kw in (
        ("default (for-loop)", {"foreach": False}),
        ("foreach", {"foreach": True}),
        ("fused", {"fused": True}),
    ):
        whole, update = step_times(args.hidden, args.classes, args.steps, **kw)
        print(f"| {name} | {whole:.0f} | {update:.0f} |")


if __name__ == "__main__":
    main()
