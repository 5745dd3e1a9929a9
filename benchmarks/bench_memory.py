"""Peak memory of a fit on many decisions, as a multiple of the feature array.

How it is measured (Linux): the process's resident set before the features exist is the
baseline; the features (``[N, A, K]`` float64 distances, ``[N, K]`` presence) are then built and
validated; the kernel's peak-RSS counter (``VmHWM``) is reset (``echo 5 > /proc/self/clear_refs``)
so that the features' own construction is not counted; then the objective is built and fitted
(L-BFGS, one start). Reported: ``(VmHWM - baseline) / feature bytes``, i.e. the features
themselves count 1; everything the fit adds (the objective's layout on the device, gradients,
the optimizer) is the rest. Each dtype runs in a fresh process. Also shown: what making the
features left in the process beyond their own bytes (the random draws' temporaries, kept by
the allocator: part of the peak before any pmirl code runs), the layout's share, and the fit's
own peak, ``(VmHWM - RSS after the features) / feature bytes + 1``.

Run: ``python benchmarks/bench_memory.py [--decisions 1000000] [--iterations 20]``
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

PROBE = """
import sys
import numpy as np
from pmirl.features import Demonstrations, Features
from pmirl.fitting import fit_lbfgs
from pmirl.model import ModularModel
from pmirl.modules import Module
from pmirl.objective import Objective

def kib(field):
    for line in open("/proc/self/status"):
        if line.startswith(field):
            return int(line.split()[1]) * 1024

n, iterations, dtype, layout = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], sys.argv[4]
model = ModularModel(tuple(Module(f"m{i}", discount_bounds=(0.1, 0.9)) for i in range(3)),
                     estimate_eta=True)
small = np.random.default_rng(1)
tiny = Features(small.uniform(0, 5, (64, 7, 3)), np.ones((64, 3), bool), np.arange(3),
                model.module_names)
fit_lbfgs(Objective(model, Demonstrations(tiny, small.integers(0, 7, 64)), dtype=dtype),
          n_starts=1, max_iterations=2)  # import and warm up JAX before the baseline
baseline = kib("VmRSS")
rng = np.random.default_rng(0)
features = Features(rng.uniform(0, 5, (n, 7, 3)), rng.random((n, 3)) > 0.1, np.arange(3),
                    model.module_names)
demos = Demonstrations(features, rng.integers(0, 7, n))
size = features.distance.nbytes + features.present.nbytes
built = kib("VmRSS")  # the features, and what making them left in the allocator
open("/proc/self/clear_refs", "w").write("5")
objective = Objective(model, demos, dtype=dtype, layout=layout)
assert objective.layout == layout
layout = kib("VmHWM")
result = fit_lbfgs(objective, n_starts=1, max_iterations=iterations)
peak = kib("VmHWM")
fields = (f"{dtype} {objective.layout}", size, peak - baseline, result.n_evaluations,
          built - baseline, layout - built)
print(",".join(map(str, fields)))
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--decisions", type=int, default=1_000_000)
    parser.add_argument("--iterations", type=int, default=20)
    args = parser.parse_args()
    if not Path("/proc/self/clear_refs").exists():
        sys.exit("needs Linux's /proc/self/clear_refs to reset the peak resident set")
    print(f"{args.decisions} decisions x 7 actions x 3 modules, L-BFGS, {args.iterations} its")
    print(
        f"{'dtype, layout':>14} | {'features MB':>11} | {'peak MB':>8} | peak / features | "
        f"{'left by making them':>19} | {'layout':>6} | fit's own peak / features"
    )
    for dtype, layout in (("float64", "copy"), ("float64", "shared"), ("float32", "copy")):
        out = (
            subprocess.run(
                [
                    sys.executable,
                    "-c",
                    PROBE,
                    str(args.decisions),
                    str(args.iterations),
                    dtype,
                    layout,
                ],
                capture_output=True,
                text=True,
                check=True,
            )
            .stdout.strip()
            .splitlines()[-1]
        )
        dtype, size, peak, _, built, layout = (int(v) if v.isdigit() else v for v in out.split(","))
        own = (peak - built + size) / size  # the features at their size, without the slack
        print(
            f"{dtype:>14} | {size / 1e6:>11.0f} | {peak / 1e6:>8.0f} | {peak / size:>14.2f}x | "
            f"{(built - size) / size:>18.2f}x | {layout / size:>5.2f}x | {own:.2f}x"
        )


if __name__ == "__main__":
    main()
