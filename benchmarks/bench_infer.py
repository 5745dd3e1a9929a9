"""Benchmark of ``pmirl infer``'s sampler: NUTS on one task of the walking data.

Each chain method runs in a fresh process (``parallel`` needs one CPU device per chain, set
before JAX starts: ``numpyro.set_host_device_count``). The reference measured in the same run is
one gradient of the population log likelihood (the unit of NUTS work) and a pooled maximum
likelihood fit (L-BFGS) of the same decisions.

    python benchmarks/bench_infer.py --data /path/to/vr-walking --task 4
    python benchmarks/bench_infer.py --data DIR --methods vectorized,parallel --draws 1000
    python benchmarks/bench_infer.py --simulate 20 --task 4 --methods parallel
    python benchmarks/bench_infer.py --data DIR --ref-src /path/to/reference/checkout/src

``--simulate N`` generates a study of N synthetic subjects (``--trials`` per subject, task
``--task``, seed ``--seed``; :func:`pmirl.navigation.simulate.simulate_to_folder`, what
``pmirl simulate`` writes) in a temporary folder and benchmarks it. ``--ref-src DIR`` runs every
chain method a second time with ``DIR`` first on ``PYTHONPATH`` (e.g. a ``git worktree`` of the
commit before a change), alternating with this checkout's run, so that both see the same load.

Prints a table (stdout): wall time (compile + warm start + warm-up + draws), CPU time of the
sampling process (user + system; on a machine shared with other work the wall time grows, the
CPU time much less: on an idle 2-core machine, ``parallel`` chains take about CPU / 2 of wall
time), sampling time, mean leapfrog steps per draw, the share of draws at the maximum tree
depth, the final step size, the mean acceptance probability, bulk ESS per second, R-hat,
divergences; and the load average at the start and the end.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time


def simulated_study(n_subjects: int, n_trials: int, task: int, seed: int, out: str) -> str:
    """Write a synthetic study (vr-walking layout) to ``out``; return its data folder."""
    from pmirl.navigation.simulate import simulate_to_folder

    simulate_to_folder(task, n_subjects, n_trials, seed, out)
    return os.path.join(out, "vr-walking")


def _data(path: str, task: int):
    from pmirl.data.io import read_trials
    from pmirl.population.study import task_data

    trials, _ = read_trials(path, tasks=[task])
    return task_data(trials, task)[0]


def _cpu_s() -> float:
    """CPU seconds (user + system) of this process, all its threads: the work itself, which
    other processes on a shared machine do not inflate the way they inflate wall time."""
    import resource

    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def worker(args) -> None:
    if args.worker == "parallel":
        import numpyro

        numpyro.set_host_device_count(args.chains)
    import warnings

    import numpy as np

    from pmirl.navigation.fit import navigation_model
    from pmirl.population.infer import Sampler, infer

    data = _data(args.data, args.task)
    fields = ("chains", "warmup", "draws", "seed", "target_accept", "max_tree_depth", "init")
    options = {name: getattr(args, name) for name in (*fields, "dtype")}
    sampler = Sampler(chain_method=args.worker, **options)
    start, cpu = time.perf_counter(), _cpu_s()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        post = infer(data, navigation_model(), sampler=sampler, warn=False)
    wall, cpu = time.perf_counter() - start, _cpu_s() - cpu
    d = post.diagnostics
    stats = post.idata.sample_stats
    print(
        json.dumps(
            {
                "method": args.worker,
                "wall_s": wall,
                "cpu_s": cpu,
                "sampling_s": post.wall_time_s,
                "steps": float(stats["n_steps"].mean()),
                "depth_max_share": float(
                    (stats["n_steps"].values >= 2**args.max_tree_depth - 1).mean()
                ),
                "step_size": float(np.median(stats["step_size"].values[:, -1])),
                "accept": float(stats["acceptance_rate"].mean()),
                "ess_bulk_min": d["ess_bulk_min"],
                "r_hat_max": d["r_hat_max"],
                "divergences": d["divergences"],
                "n_decisions": len(data),
            }
        )
    )


def reference(args) -> dict:
    import numpy as np

    from pmirl._jax import jax, jnp
    from pmirl.navigation.fit import FitSettings, fit_decisions, navigation_model
    from pmirl.population.pointwise import subject_objectives, total_log_likelihood

    data = _data(args.data, args.task)
    model = navigation_model()
    theta = model.pack([0.3, -0.2, 0.5], [0.3, 0.2, 0.6], eta=50.0)
    thetas = jnp.asarray(np.tile(theta, (data.n_subjects, 1)))
    spec, stacked = subject_objectives(model, data, dtype=args.dtype)
    grad = jax.jit(jax.grad(lambda t, s: total_log_likelihood(spec, t, s)))
    grad(thetas, stacked).block_until_ready()
    n = 200
    start = time.perf_counter()
    for _ in range(n):
        grad(thetas, stacked).block_until_ready()
    per_grad = (time.perf_counter() - start) / n
    start = time.perf_counter()
    fit_decisions(data.demos, model, FitSettings(method="lbfgs"))
    return {"grad_ms": 1e3 * per_grad, "ml_fit_s": time.perf_counter() - start, "n": len(data)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", help="data folder (vr-walking layout or generic table)")
    parser.add_argument(
        "--simulate", type=int, default=0, help="generate a study of this many subjects instead"
    )
    parser.add_argument("--trials", type=int, default=8, help="trials per subject (--simulate)")
    parser.add_argument("--ref-src", default=None, help="a reference checkout's src folder")
    parser.add_argument("--task", type=int, default=4)
    parser.add_argument("--chains", type=int, default=4)
    parser.add_argument("--warmup", type=int, default=1000)
    parser.add_argument("--draws", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--methods", default="vectorized,parallel")
    parser.add_argument("--init", default="laplace")
    parser.add_argument("--dtype", default="float32")
    parser.add_argument("--target-accept", type=float, default=0.9)
    parser.add_argument("--max-tree-depth", type=int, default=8)
    parser.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        worker(args)
        return
    if args.simulate:
        with tempfile.TemporaryDirectory(prefix="bench-infer-") as tmp:
            args.data = simulated_study(args.simulate, args.trials, args.task, args.seed, tmp)
            run(args)
    elif args.data:
        run(args)
    else:
        parser.error("give --data DIR or --simulate N")


def run(args) -> None:
    """The reference, every chain method (and code) in a fresh process, the table."""
    load_start = os.getloadavg()
    ref = reference(args)
    print(
        f"task {args.task}: {ref['n']} decisions; {args.chains} chains x "
        f"({args.warmup} warm-up + {args.draws} draws); {os.cpu_count()} CPUs; init "
        f"{args.init}, {args.dtype}, target accept {args.target_accept}, max tree depth "
        f"{args.max_tree_depth}",
        file=sys.stderr,
    )
    rows = []
    sources = [("this checkout", None)] + ([("reference", args.ref_src)] if args.ref_src else [])
    for method, (label, src) in [(m, s) for m in args.methods.split(",") for s in sources]:
        cmd = (
            [sys.executable, __file__, "--worker", method]
            + [
                f"--{k}={getattr(args, k)}"
                for k in ("data", "task", "chains", "warmup", "draws", "seed", "init", "dtype")
            ]
            + [f"--target-accept={args.target_accept}", f"--max-tree-depth={args.max_tree_depth}"]
        )
        env = dict(os.environ)
        if src:
            env["PYTHONPATH"] = os.pathsep.join([src, env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
        load = os.getloadavg()[0]
        out = subprocess.run(cmd, capture_output=True, text=True, check=True, env=env).stdout
        row = json.loads(out.strip().splitlines()[-1])
        rows.append({**row, "code": label, "load": (load, os.getloadavg()[0])})
    print(
        "| code | chain method | wall s | CPU s | CPU / wall | load (1 min) start-end "
        "| sampling s | steps/draw | at max depth | step size "
        "| accept | ESS bulk min | ESS/s | R-hat max | divergences |"
    )
    print("| --- " * 15 + "|")
    for r in rows:
        print(
            f"| {r['code']} | {r['method']} | {r['wall_s']:.0f} | {r['cpu_s']:.0f} | "
            f"{r['cpu_s'] / r['wall_s']:.2f} | {r['load'][0]:.1f}-{r['load'][1]:.1f} | "
            f"{r['sampling_s']:.0f} | "
            f"{r['steps']:.0f} | "
            f"{100 * r['depth_max_share']:.0f}% | {r['step_size']:.3f} | {r['accept']:.2f} | "
            f"{r['ess_bulk_min']:.0f} | {r['ess_bulk_min'] / r['wall_s']:.2f} | "
            f"{r['r_hat_max']:.3f} | {r['divergences']} |"
        )
    load_end = os.getloadavg()
    print(
        f"\nreference (same run): one gradient of the population log likelihood "
        f"{ref['grad_ms']:.2f} ms; pooled ML fit (L-BFGS, 4 starts) {ref['ml_fit_s']:.1f} s; "
        f"load average (1, 5, 15 min) at start {_load(load_start)}, at end {_load(load_end)}"
    )


def _load(values) -> str:
    return ", ".join(f"{v:.1f}" for v in values)


if __name__ == "__main__":
    main()
