"""CoCo's training step time on the CPU: the paper's network, with each of torch's Adam kernels.

One step is the paper's recipe (batch 20, cross-entropy, Adam lr 3e-4, weight decay 1e-5) on a
17 → hidden → classes MLP. The output layer has hidden × classes weights, so the optimizer update,
not the forward pass, dominates; the kernels compute the same update. Median ms per whole step and
per update, after 3 warm-up steps.

    python benchmarks/run.py coco_step --hidden 10000 --classes 4832
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from harness import Row, suite

KERNELS = {"for-loop": {"foreach": False}, "foreach": {"foreach": True}, "fused": {"fused": True}}


@dataclass(frozen=True)
class Args:
    hidden: int = field(default=10_000, metadata={"help": "hidden units (the paper's: 10 000)"})
    classes: int = field(default=4832, metadata={"help": "output classes (strategies)"})
    steps: int = field(default=20, metadata={"help": "timed steps per kernel"})
    threads: int = field(default=2, metadata={"help": "torch threads"})

    def __post_init__(self) -> None:
        if min(self.hidden, self.classes, self.steps, self.threads) < 1:
            raise ValueError(f"coco_step needs positive sizes, got {self}")


def step_times(hidden: int, classes: int, steps: int, **adam: bool) -> tuple[float, float]:
    """Median ms per whole step and per optimizer update."""
    import torch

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


@suite("coco_step", Args)
def run(args: Args) -> list[Row]:
    """Median ms per training step (and its optimizer update) with each Adam kernel."""
    try:
        import torch
    except ImportError as e:
        raise SystemExit(f"coco_step needs torch: pip install -e '.[learn]' ({e})") from None
    torch.set_num_threads(args.threads)
    rows = []
    for name, kw in KERNELS.items():
        whole, update = step_times(args.hidden, args.classes, args.steps, **kw)
        p = {
            "kernel": name,
            "hidden": args.hidden,
            "classes": args.classes,
            "batch": 20,
            "threads": args.threads,
        }
        rows += [Row("step_median", whole, "ms", p), Row("update_median", update, "ms", p)]
    return rows
