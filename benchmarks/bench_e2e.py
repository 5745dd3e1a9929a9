"""End to end: wall and CPU time of pmirl commands, with same-run references (issue 11's aims).

Each command runs in its own process (``pmirl ...``, see :data:`LAUNCH`), in these variants, one
after another in this run:

- *reference* (with ``--reference-src DIR``): an older checkout's ``src`` (e.g. made with
  ``git worktree add --detach DIR COMMIT``) first on ``PYTHONPATH``: the previous code path,
  compilation cache off; *reference, cold cache* / *reference, warm cache*: the same code with
  a cache folder of its own, new and then again (a fair reference for the *warm cache* runs);
- *no cache, 1 thread*: this code with the compilation cache off (``PMIRL_JAX_CACHE=off``) and
  the fits one at a time (``PMIRL_THREADS=1``);
- *cold cache*: a new, empty cache folder; fits on the cores;
- *warm cache*: the same folder again (what every later run of the command sees);
- *warm cache, 1 thread*: the same, with the fits one at a time (what the threads bring).

Reported per run: wall seconds, CPU seconds of the process (user + system; far less sensitive
than wall time to other work on a shared machine) and the 1-minute load average before and
after. The JSON of each run is kept (``--out``) so that results can be compared.

Run: ``python benchmarks/bench_e2e.py --data ../shared/data/vr-walking [--study DIR]
[--reference-src DIR] [--src DIR] [--commands table-4.2 table-4.1 demo demo-study]
[--variants ...] [--rounds N]`` (``--src``: a snapshot of this checkout's ``src``, so that
edits made while it runs do not enter the measurement; ``--rounds``: the variants again, in
turn, so that a change of the machine's load hits all of them; a *warm* variant is warm only
after its *cold* one)
(``--study``: a larger study in the vr-walking layout, e.g. ``pmirl simulate --subjects 22``,
for ``demo-study``).
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

VARIANTS = (
    "reference",
    "reference, cold cache",
    "reference, warm cache",
    "no cache, 1 thread",
    "cold cache",
    "warm cache",
    "warm cache, 1 thread",
)
LAUNCH = "from pmirl.cli import main; main()"
"""The command line of a run (``pmirl ARGS``, importing pmirl from ``PYTHONPATH`` first)."""


def command_args(name: str, data: str | None, study: str | None, out: Path) -> list[str]:
    """The pmirl arguments of a benchmarked command writing into ``out``."""
    if name == "table-4.2":
        return ["reproduce", "table-4.2", "--data", str(data), "--out", str(out), "--force"]
    if name == "table-4.1":
        return ["reproduce", "table-4.1", "--out", str(out), "--force"]
    if name == "demo":
        return ["demo", "--out", str(out), "--force", "--quiet"]
    if name == "demo-study":
        return ["demo", "--data", str(study), "--out", str(out), "--force", "--quiet"]
    raise ValueError(f"unknown command {name!r}")


def variant_env(
    variant: str, cache: Path, reference_src: str | None, src: str | None = None
) -> dict[str, str]:
    """The environment of one variant (module docstring); ``src``: the code of the others."""
    env = dict(os.environ)
    env.pop("PMIRL_THREADS", None)
    if src:
        env["PYTHONPATH"] = str(src)
    if variant == "reference":
        env["PYTHONPATH"] = str(reference_src)
        env["PMIRL_JAX_CACHE"] = "off"
    elif variant.startswith("reference"):
        env["PYTHONPATH"] = str(reference_src)
        env["PMIRL_JAX_CACHE"] = str(cache.with_name(cache.name + "-reference"))
    elif variant == "no cache, 1 thread":
        env["PMIRL_JAX_CACHE"] = "off"
        env["PMIRL_THREADS"] = "1"
    else:
        env["PMIRL_JAX_CACHE"] = str(cache)
        if variant.endswith("1 thread"):
            env["PMIRL_THREADS"] = "1"
    return env


def timed(args: list[str], env: dict[str, str], log: Path) -> dict:
    """Run ``pmirl args`` in a new process; wall and CPU seconds, load before and after."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    load0 = os.getloadavg()[0]
    start = time.perf_counter()
    with log.open("w") as handle:
        done = subprocess.run(
            [sys.executable, "-c", LAUNCH, *args], env=env, stdout=handle, stderr=handle
        )
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {
        "wall": wall,
        "cpu": cpu,
        "load": (load0, os.getloadavg()[0]),
        "ok": done.returncode == 0,
    }


def table(rows: list[dict]) -> str:
    """The Markdown table of the runs, with the speed-up over the first variant of a command."""
    lines = [
        "| command | variant | wall s | CPU s | load before / after | wall vs first |",
        "| --- | --- | ---: | ---: | --- | ---: |",
    ]
    first: dict[str, float] = {}
    for r in rows:
        base = first.setdefault(r["command"], r["wall"])
        status = "" if r["ok"] else " (FAILED, see log)"
        lines.append(
            f"| {r['command']} | {r['variant']}{status} | {r['wall']:.1f} | {r['cpu']:.1f} | "
            f"{r['load'][0]:.1f} / {r['load'][1]:.1f} | {base / r['wall']:.2f}x |"
        )
    return "\n".join(lines)


def summary(rows: list[dict]) -> str:
    """Per command and variant: the runs, median wall and CPU seconds, the loads seen."""
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["command"], r["variant"]), []).append(r)
    lines = [
        "| command | variant | runs | median wall s | median CPU s | load range |",
        "| --- | --- | ---: | ---: | ---: | --- |",
    ]
    for (command, variant), runs in groups.items():
        loads = [x for r in runs for x in r["load"]]
        lines.append(
            f"| {command} | {variant} | {len(runs)} | "
            f"{statistics.median(r['wall'] for r in runs):.1f} | "
            f"{statistics.median(r['cpu'] for r in runs):.1f} | "
            f"{min(loads):.1f} to {max(loads):.1f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", help="the vr-walking folder (for table-4.2)")
    parser.add_argument("--study", help="a larger study folder (for demo-study)")
    parser.add_argument("--reference-src", help="an older checkout's src folder")
    parser.add_argument(
        "--src", help="a copy of this checkout's src to run (default: the installed pmirl)"
    )
    parser.add_argument(
        "--commands", nargs="+", default=["table-4.2", "table-4.1", "demo", "demo-study"]
    )
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=VARIANTS)
    parser.add_argument("--out", type=Path, default=None, help="keep outputs and logs here")
    parser.add_argument(
        "--rounds",
        type=int,
        default=1,
        help="run the variants this many times, alternating (the summary shows medians)",
    )
    args = parser.parse_args(argv)
    variants = [v for v in args.variants if v != "reference" or args.reference_src]
    out = args.out or Path(tempfile.mkdtemp(prefix="pmirl-bench-e2e-"))
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for name in args.commands:
        if (name == "table-4.2" and not args.data) or (name == "demo-study" and not args.study):
            print(f"skipping {name}: no --data / --study", file=sys.stderr)
            continue
        cache = out / f"cache-{name}"  # a new folder per command: its cold run is cold
        for round_, variant in ((r, v) for r in range(args.rounds) for v in variants):
            if round_ and "cold" in variant:
                continue  # a cache is cold once
            tag = f"{name}-{variant.replace(' ', '-').replace(',', '')}-{round_}"
            cmd = command_args(name, args.data, args.study, out / tag)
            env = variant_env(variant, cache, args.reference_src, args.src)
            run = timed(cmd, env, out / f"{tag}.log")
            rows.append({"command": name, "variant": variant, **run})
            print(
                f"{name:12s} {variant:20s} {run['wall']:7.1f} s wall {run['cpu']:7.1f} s CPU "
                f"load {run['load'][0]:.1f}/{run['load'][1]:.1f}",
                file=sys.stderr,
                flush=True,
            )
    print(f"\nOutputs and logs: {out}\n")
    print(table(rows))
    if args.rounds > 1:
        print("\nMedians over the rounds:\n")
        print(summary(rows))


if __name__ == "__main__":
    main()
