"""The population commands: ``pmirl infer`` (hierarchical Bayesian fit) and ``pmirl compare``.

Both take the shared reading, run and cluster options (:mod:`pmirl.cli._common`) and the
sampler's (:data:`SAMPLING`). With ``--scheduler`` or ``--workers`` every NUTS chain is a Dask
work unit seeded from ``--seed`` and its chain number (:mod:`pmirl.population.infer`): the
posterior is the same for any number of workers.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import typer

from pmirl.cli._common import (
    DASK,
    READING,
    RUN,
    Cluster,
    OptionGroup,
    Out,
    Reading,
    Run,
    _done,
    _json,
    check_output,
    with_options,
)

Chains = Annotated[int, typer.Option("--chains", min=1, help="NUTS chains.")]
Draws = Annotated[int, typer.Option("--draws", min=1, help="Kept draws per chain.")]
Warmup = Annotated[
    int, typer.Option("--warmup", min=1, help="Warm-up (adaptation) steps per chain.")
]
ChainMethod = Annotated[
    str,
    typer.Option(
        "--chain-method",
        help="'parallel' (one CPU device per chain), 'vectorized', 'sequential' or 'units' "
        "(one work unit per chain; the default on a Dask cluster).",
    ),
]
AdaptMass = Annotated[
    str,
    typer.Option(
        "--adapt-mass",
        help="'auto' (re-estimate the dense mass matrix in the warm-up only from at least as "
        "many draws as it has dimensions, else keep the Laplace start's), 'always' or 'never'.",
    ),
]
TaskList = Annotated[list[int], typer.Option("--task", help="Task(s) (repeatable).")]
DataArg = Annotated[Path, typer.Argument(help="Data folder or file.")]


@dataclass(frozen=True)
class Sampling:
    """``--chains``, ``--warmup``, ``--draws``, ``--chain-method``, ``--adapt-mass``."""

    chains: int = 4
    warmup: int = 1000
    draws: int = 1000
    chain_method: str = "parallel"
    adapt_mass: str = "auto"

    def sampler(self, seed: int):
        """The :class:`pmirl.population.infer.Sampler` of these options and ``seed``."""
        from pmirl.population.infer import Sampler

        return Sampler(
            self.chains,
            self.warmup,
            self.draws,
            seed,
            self.chain_method,
            adapt_mass=self.adapt_mass,
        )


SAMPLING = OptionGroup(
    "sampling",
    Sampling,
    (
        ("chains", Chains, 4),
        ("warmup", Warmup, 1000),
        ("draws", Draws, 1000),
        ("chain_method", ChainMethod, "parallel"),
        ("adapt_mass", AdaptMass, "auto"),
    ),
)
"""The sampler's options -> ``sampling: Sampling``."""


def register(app: typer.Typer) -> None:
    """Add ``infer`` and ``compare`` to ``app``."""
    app.command("infer")(infer_command)
    app.command("compare")(compare_command)


def read_groups(path: Path) -> dict[str, str]:
    """Subject -> group from a CSV file with columns ``subject`` and ``group``.

    Raises:
        ValueError: the columns are missing, or a subject is listed twice with two groups.
    """
    with Path(path).open(newline="") as f:
        reader = csv.DictReader(f)
        if not reader.fieldnames or not {"subject", "group"} <= set(reader.fieldnames):
            raise ValueError(f"{path}: needs the columns 'subject' and 'group'")
        out: dict[str, str] = {}
        for line, row in enumerate(reader, start=2):
            subject, group = row["subject"].strip(), row["group"].strip()
            if out.setdefault(subject, group) != group:
                raise ValueError(f"{path}, line {line}: subject {subject} has two groups")
    return out


def _prepare(out: Path, run: Run, sampling: Sampling, cluster: Cluster):
    """Check the output folder and return the sampler: on a cluster its chains are work units;
    for ``parallel`` chains, one JAX CPU device per chain (set before JAX runs anything)."""
    from pmirl.population.infer import use_host_devices

    check_output(out, "dir", run.force)
    on_cluster = cluster.scheduler is not None or (cluster.workers or 1) > 1
    if on_cluster and sampling.chain_method == "parallel":  # the default: units there
        sampling = Sampling(sampling.chains, sampling.warmup, sampling.draws, "units")
    if sampling.chain_method == "parallel":
        use_host_devices(sampling.chains)
    return sampling.sampler(run.seed)


@with_options(SAMPLING, READING, RUN, DASK)
def infer_command(
    data: DataArg,
    task: TaskList,
    out: Out = Path("pmirl-infer"),
    groups: Annotated[
        Path | None,
        typer.Option("--groups", help="CSV file: subject,group (default: the data's group)."),
    ] = None,
    ppc_draws: Annotated[
        int, typer.Option("--ppc-draws", help="Posterior draws walked per trial (0: no PPC).")
    ] = 10,
    *,
    sampling: Sampling,
    reading: Reading,
    run: Run,
    cluster: Cluster,
) -> None:
    """Hierarchical Bayesian fit per task (NUTS): posterior.nc, summary.json, tables, figures."""
    from pmirl.population.study import infer_study

    sampler = _prepare(out, run, sampling, cluster)
    trials, _ = reading.read(data, task, run.quiet)
    mapping = read_groups(groups) if groups is not None else None
    with cluster.context():
        result = infer_study(
            trials,
            sorted(set(task)),
            out,
            sampler,
            groups=mapping,
            ppc_draws=ppc_draws,
            progress=not run.quiet,
        )
    for number, summary in result["tasks"].items():
        _print_task(number, summary)
    _done(result, out)


def _print_task(number, summary: dict) -> None:
    """The diagnostics and population intervals of one task (stdout)."""
    diag = summary["diagnostics"]
    print(
        f"task {number}: r_hat_max {diag['r_hat_max']:.3f}, ess_bulk_min "
        f"{diag['ess_bulk_min']:.0f}, divergences {diag['divergences']}"
    )
    for module, values in summary.get("population", {}).items():
        if module != "eta":
            r, g = values["reward"], values["discount"]
            print(
                f"  {module:>10}: reward {r['mean']:+.3f} [{r['low']:+.3f}, {r['high']:+.3f}]"
                f"  discount {g['mean']:.3f} [{g['low']:.3f}, {g['high']:.3f}]"
            )


@with_options(SAMPLING, READING, RUN, DASK)
def compare_command(
    data: DataArg,
    task: Annotated[int, typer.Option("--task", help="The task.")],
    out: Out = Path("pmirl-compare"),
    max_refits: Annotated[
        int, typer.Option("--max-refits", help="Exact refits of high Pareto-k trials per model.")
    ] = 8,
    folds: Annotated[int, typer.Option("--folds", help="CV folds of the ML fits.")] = 4,
    *,
    sampling: Sampling,
    reading: Reading,
    run: Run,
    cluster: Cluster,
) -> None:
    """Leave-one-trial-out model comparison (pooled / independent / hierarchical, module
    subsets) and ML AIC/BIC/CV: compare.json, loo.csv, ml.csv, compare.md, compare.png."""
    from pmirl.population.study import compare_study, frame_markdown

    sampler = _prepare(out, run, sampling, cluster)
    trials, _ = reading.read(data, [task], run.quiet)
    with cluster.context():
        result = compare_study(
            trials, task, out, sampler, max_refits=max_refits, ml_folds=folds, seed=run.seed
        )
    import pandas as pd

    print(frame_markdown(pd.DataFrame(result["loo"])))
    _json(out / "compare.json", {k: v for k, v in result.items() if k != "files"})
    _done(result, out)
