"""Bayesian IRL (PolicyWalk) chain speed and the wall time of the Figure 4.2 reproduction.

1. Seconds per 1,000 PolicyWalk steps on the default 10x10 gridworld (Figure 4.2's Config:
   alpha, r_max, delta, prior, chain length) for a few sample counts, median over a few chains.
2. Wall time of the full default Figure 4.2 reproduction (``--quick``: 2 layouts and sizes
   10, 100, 400), with the mean time per fit of each learner split into jit compilation (the
   modular fits compile a fresh Objective every time) and the fit itself.

Run: ``PYTHONPATH=src python benchmarks/bench_birl.py [--quick] [--skip-full] [--chains 3]``.
OPENBLAS_NUM_THREADS=1 is set here before NumPy is imported: the chain's matrices are 100 x 100,
and multithreaded BLAS on a loaded 2-core machine made chains 4-8 times slower.
"""

from __future__ import annotations

import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"
os.environ["OMP_NUM_THREADS"] = "1"

import argparse  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from pmirl.experiments.figure_4_2 import (  # noqa: E402
    METHOD_LABELS,
    Config,
    birl_mdp,
    expert_samples,
    fit_birl,
    make_layout,
    run,
)
from pmirl.report import markdown_table  # noqa: E402


def chain_speed(config: Config, sample_counts: list[int], chains: int) -> list[list]:
    """Rows: samples, median s per 1000 steps, min, acceptance, policy solves per 1000 steps."""
    mdp = birl_mdp(config)
    layout = make_layout(config, 0)
    rows = []
    for n in sample_counts:
        per_k, acc, solves = [], [], []
        for c in range(chains):
            demos = expert_samples(config, layout, n, seed=c)
            res = fit_birl(config, mdp, demos, seed=c)
            per_k.append(1000.0 * res["chain_time_s"] / config.birl_walk.n_steps)
            acc.append(res["acceptance_rate"])
            solves.append(1000.0 * res["n_policy_solves"] / config.birl_walk.n_steps)
        rows.append(
            [
                str(n),
                f"{np.median(per_k):.3f}",
                f"{np.min(per_k):.3f}",
                f"{np.mean(acc):.2f}",
                f"{np.mean(solves):.0f}",
            ]
        )
    return rows


def full_run(config: Config, out: Path | None) -> tuple[float, list[list]]:
    """Wall time of ``run(config)`` and the per-learner mean times per fit."""
    with tempfile.TemporaryDirectory() as tmp:
        target = out or Path(tmp)
        start = time.perf_counter()
        result = run(config, target, progress=False)
        wall = time.perf_counter() - start
    rows = []
    for method in config.methods:
        recs = [r for r in result["records"] if r["method"] == method]
        rows.append(
            [
                METHOD_LABELS[method],
                str(len(recs)),
                f"{np.mean([r['wall_time_s'] for r in recs]):.3f}",
                f"{np.mean([r['compile_time_s'] for r in recs]):.3f}",
                f"{np.mean([r['fit_time_s'] for r in recs]):.3f}",
                f"{np.sum([r['wall_time_s'] for r in recs]):.1f}",
            ]
        )
    reach = result["reach"]["first_size"]
    print(
        "first size with mean agreement >= 0.95:", ", ".join(f"{m}: {n}" for m, n in reach.items())
    )
    return wall, rows


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--samples",
        type=int,
        nargs="+",
        default=[10, 100, 400],
        help="sample counts for the chain-speed table",
    )
    parser.add_argument("--chains", type=int, default=3, help="chains per sample count")
    parser.add_argument(
        "--quick",
        action="store_true",
        help="a smaller reproduction (2 layouts, sizes 10, 100, 400)",
    )
    parser.add_argument("--skip-full", action="store_true", help="only the chain-speed table")
    parser.add_argument("--out", type=Path, default=None, help="keep the reproduction's files")
    args = parser.parse_args()

    config = Config()
    walk = config.birl_walk
    print(
        f"PolicyWalk on a {config.size}x{config.size} grid: {walk.n_steps} steps, "
        f"alpha={walk.alpha}, r_max={walk.r_max}, delta={walk.delta}, "
        f"prior scale={walk.prior_scale}, gamma={config.birl_gamma}\n"
    )
    print(
        markdown_table(
            chain_speed(config, args.samples, args.chains),
            ["samples", "s / 1000 steps (median)", "min", "acceptance", "policy solves / 1000"],
        )
    )
    if args.skip_full:
        return
    if args.quick:
        config = Config(n_repetitions=2, sample_sizes=(10, 100, 400))
    label = "quick" if args.quick else "full default"
    print(
        f"\n{label} Figure 4.2 reproduction: {config.n_repetitions} layouts x "
        f"{len(config.sample_sizes)} sizes x {len(config.methods)} learners"
    )
    wall, rows = full_run(config, args.out)
    print(
        markdown_table(rows, ["learner", "fits", "s per fit", "of which compile", "fit", "total s"])
    )
    print(f"\nwall time of the {label} reproduction: {wall:.1f} s")


if __name__ == "__main__":
    main()
