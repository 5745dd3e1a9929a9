"""Every experiment of the package, in one registry: the thesis's tables and figures and the
studies around them.

An experiment is a module of :mod:`pmirl.experiments` with a ``Config`` dataclass and
``run(config, out, progress=True, **inputs) -> ExperimentResult``; it imports no other
experiment. The registry lists each one (:class:`Experiment`: its name, module, whether it needs
a data folder, its command-line options), and

- ``pmirl reproduce NAME`` has one command per entry, generated from it
  (:mod:`pmirl.cli.reproduce`); every command gets ``--out``, ``--seed`` (when the config is
  seeded) and ``--quiet``, ``--data`` when the experiment needs data (with the cut-offs,
  :data:`CUTOFFS`, in its options), and ``--scheduler`` / ``--workers`` when it fits more
  than one model (:attr:`Experiment.many_fits`);
- the demo composes experiments through :func:`run` (no experiment imports another).

Adding an experiment: write its module, then one :func:`register` call (or an entry in
:data:`EXPERIMENTS` below).
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

from pmirl.data.trial import DEFAULT_CUTOFFS
from pmirl.fitting import METHODS
from pmirl.modules import OBJECT_MODES


@dataclasses.dataclass(frozen=True)
class ExperimentResult:
    """What every experiment's ``run`` returns.

    Attributes:
        name: the experiment (its registry name, e.g. ``"figure-4.4"``).
        summary: the JSON-ready content (also written to the experiment's JSON file).
        files: every file written, by role (``"png"``, ``"csv"``, ``"json"``, ...).

    ``result[key]`` is ``result.summary[key]``.
    """

    name: str
    summary: dict
    files: dict[str, Path]

    def __post_init__(self) -> None:
        object.__setattr__(self, "files", {k: Path(v) for k, v in self.files.items()})

    def __getitem__(self, key: str) -> Any:
        return self.summary[key]

    def __contains__(self, key: object) -> bool:
        return key in self.summary

    def get(self, key: str, default: Any = None) -> Any:
        """``summary.get(key, default)``."""
        return self.summary.get(key, default)


def parse_floats(text: str, n: int | None = None, what: str = "value") -> tuple[float, ...]:
    """``"1,1,0.9,0.5"`` -> ``(1.0, 1.0, 0.9, 0.5)``, checking the count.

    Raises:
        ValueError: naming ``what`` and the text.
    """
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError as err:
        raise ValueError(f"{what}: '{text}' is not a comma-separated list of numbers") from err
    if n is not None and len(values) != n:
        raise ValueError(f"{what}: expected {n} numbers, got {len(values)} in '{text}'")
    return values


@dataclasses.dataclass(frozen=True)
class Option:
    """One command-line option of an experiment and the config fields it sets.

    Attributes:
        name: the option (``--name``, underscores as dashes) and the keyword it arrives as.
        kind: its type: ``int``, ``float``, ``bool``, ``str`` or ``list[str]`` (repeatable).
        help: one line of help.
        default: its default (None for an optional option).
        choices: the allowed values of a ``str`` option.
        fields: value -> config fields (default ``{field: value}``).
        field: the config field it sets when ``fields`` is not given (default ``name``).

    A dotted field (``"fits.folds"``) sets a field of a settings dataclass nested in the config
    (:func:`nested_fields`), so that an option keeps its name when its setting moves into one.
    """

    name: str
    kind: Any
    help: str
    default: Any = None
    choices: tuple[str, ...] | None = None
    fields: Callable[[Any], dict] | None = None
    field: str | None = None

    def config_fields(self, value: Any) -> dict:
        """The config fields this option's ``value`` sets (none for an unset option)."""
        if value is None:
            return {}
        if self.fields is not None:
            return self.fields(value)
        return {self.field or self.name: value}


@dataclasses.dataclass(frozen=True)
class Experiment:
    """A registered experiment.

    Attributes:
        name: its name (``pmirl reproduce NAME``), e.g. ``"table-4.2"``.
        module: the module holding ``Config`` and ``run``.
        help: one line describing it.
        needs_data: whether it reads a data folder (``Config.data``, ``--data``).
        options: its own command-line options (besides out, data, seed, quiet).
        default_out: the default output folder.
        many_fits: it fits more than one model (its command takes ``--scheduler`` and
            ``--workers``: the run's work units go to that Dask cluster,
            :func:`pmirl.parallel.cluster`).
    """

    name: str
    module: str
    help: str
    needs_data: bool = False
    options: tuple[Option, ...] = ()
    default_out: str | None = None
    many_fits: bool = True

    def load(self) -> ModuleType:
        """The experiment's module (imported on first use)."""
        return importlib.import_module(self.module)

    @property
    def seeded(self) -> bool:
        """Whether its config takes a ``seed``."""
        return "seed" in {f.name for f in dataclasses.fields(self.load().Config)}

    @property
    def out(self) -> Path:
        """The default output folder (``results/NAME``)."""
        return Path(self.default_out or f"results/{self.name}")

    def config(self, **fields: Any):
        """The experiment's ``Config`` with ``fields`` (dotted keys: :func:`nested_fields`)."""
        config = self.load().Config
        return config(**nested_fields(config, fields))

    def config_from_options(self, **values: Any):
        """The ``Config`` of command-line values: each :class:`Option` maps its value to
        fields; ``data`` and ``seed`` go to the fields of the same name."""
        fields: dict = {}
        for key in ("data", "seed"):
            if values.get(key) is not None:
                fields[key] = values[key]
        for option in self.options:
            fields.update(option.config_fields(values.get(option.name)))
        return self.config(**fields)

    def run(self, config=None, out: str | Path | None = None, progress: bool = True, **inputs):
        """Run it: ``module.run(config, out, progress, **inputs)`` -> :class:`ExperimentResult`."""
        result = self.load().run(config, Path(out or self.out), progress=progress, **inputs)
        if not isinstance(result, ExperimentResult):
            raise TypeError(f"{self.module}.run returned {type(result).__name__}")
        return result


def nested_fields(cls: type, fields: dict[str, Any]) -> dict[str, Any]:
    """The keyword arguments of the dataclass ``cls`` for ``fields``, where a dotted key sets a
    field of a nested settings dataclass: ``{"fits.folds": 2}`` -> ``{"fits": replace(fits,
    folds=2)}``, ``fits`` being ``fields["fits"]`` when given, else the field's default.

    Raises:
        ValueError: ``cls`` has no such field, or the field holds no dataclass (e.g. None).
    """
    flat = {k: v for k, v in fields.items() if "." not in k}
    inner: dict[str, dict[str, Any]] = {}
    for key, value in fields.items():
        if "." in key:
            name, rest = key.split(".", 1)
            inner.setdefault(name, {})[rest] = value
    known = {f.name: f for f in dataclasses.fields(cls)}
    for name, values in inner.items():
        if name not in known:
            raise ValueError(f"{cls.__name__} has no field {name!r} (setting {sorted(values)})")
        base = flat[name] if name in flat else _default(known[name])
        if not dataclasses.is_dataclass(base):
            raise ValueError(
                f"{cls.__name__}.{name} is {base!r}: give {name} before setting "
                + ", ".join(f"{name}.{k}" for k in sorted(values))
            )
        flat[name] = dataclasses.replace(base, **nested_fields(type(base), values))
    return flat


def _default(field: dataclasses.Field) -> Any:
    if field.default_factory is not dataclasses.MISSING:
        return field.default_factory()
    return None if field.default is dataclasses.MISSING else field.default


def _param_sets(values: list[str]) -> dict:
    return {"param_sets": tuple(parse_floats(v, 4, "--params") for v in values)}


def _quick_4_2(quick: bool) -> dict:
    return {"n_repetitions": 2, "sample_sizes": (10, 100, 400)} if quick else {}


def folds_option(field: str) -> Option:
    """``--folds``: cross-validation folds over trials (default 5), setting ``field``."""
    return Option("folds", int, "Cross-validation folds over trials.", 5, field=field)


_METHOD = Option("method", str, "Optimizer (cmaes: the thesis).", "cmaes", METHODS)
CUTOFFS = (
    Option(
        "cutoff_start",
        int,
        f"Samples dropped at the start of each trial (thesis: {DEFAULT_CUTOFFS[0]}).",
        DEFAULT_CUTOFFS[0],
        field="drop_first",
    ),
    Option(
        "cutoff_end",
        int,
        f"Samples dropped at the end of each trial (thesis: {DEFAULT_CUTOFFS[1]}).",
        DEFAULT_CUTOFFS[1],
        field="drop_last",
    ),
)
"""The cut-off options every experiment that reads data takes (both formats' default)."""

EXPERIMENTS: dict[str, Experiment] = {}
"""The registry: name -> :class:`Experiment`, in the thesis's order."""


def register(experiment: Experiment) -> Experiment:
    """Add ``experiment`` to :data:`EXPERIMENTS` (a name may be registered once)."""
    if experiment.name in EXPERIMENTS:
        raise ValueError(f"experiment {experiment.name!r} is already registered")
    EXPERIMENTS[experiment.name] = experiment
    return experiment


for _experiment in (
    Experiment(
        "table-4.1",
        "pmirl.experiments.table_4_1",
        "Thesis Table 4.1: recover (r1, r2, gamma1, gamma2) on a 20 x 20 gridworld.",
        options=(
            Option(
                "objects", str, "Module objects: nearest (thesis) or sum.", "nearest", OBJECT_MODES
            ),
            Option("layouts", int, "Random layouts per task.", 10, field="n_layouts"),
            _METHOD,
            Option(
                "one_at_a_time",
                bool,
                "CMA-ES with pycma one fit at a time (default: each setting's fits at once, "
                "compiled).",
                False,
                fields=lambda v: {"batched": not v},
            ),
        ),
    ),
    Experiment(
        "figure-4.1",
        "pmirl.experiments.figure_4_1",
        "Thesis Figure 4.1: heatmaps of the modular value function, one object per module.",
        options=(
            Option(
                "params",
                list[str],
                "A parameter set 'r1,r2,gamma1,gamma2' (repeatable).",
                fields=_param_sets,
            ),
            Option("size", int, "Grid side.", 20),
        ),
        many_fits=False,
    ),
    Experiment(
        "figure-4.2",
        "pmirl.experiments.figure_4_2",
        "Thesis Figure 4.2: modular IRL against Bayesian IRL, policy agreement vs samples.",
        options=(
            Option(
                "repetitions", int, "Seeded repetitions per sample size.", 10, field="n_repetitions"
            ),
            Option("quick", bool, "2 repetitions, sizes 10, 100, 400.", False, fields=_quick_4_2),
        ),
    ),
    Experiment(
        "table-4.2",
        "pmirl.experiments.table_4_2",
        "Thesis Table 4.2: modular vs Reflex vs Random agents on human walking data.",
        needs_data=True,
        options=(
            folds_option("n_folds"),
            *CUTOFFS,
        ),
    ),
    Experiment(
        "figure-4.4",
        "pmirl.experiments.figure_4_4",
        "Thesis Figure 4.4: human and agent trajectories per task.",
        needs_data=True,
        options=CUTOFFS,
    ),
    Experiment(
        "figure-4.5",
        "pmirl.experiments.figure_4_5",
        "Thesis Figure 4.5: targets and obstacles hit, humans vs agents.",
        needs_data=True,
        options=CUTOFFS,
    ),
    Experiment(
        "figure-4.6",
        "pmirl.experiments.figure_4_6",
        "Thesis Figure 4.6: log likelihood over the reward weights per task.",
        needs_data=True,
        options=CUTOFFS,
    ),
    Experiment(
        "figure-4.7",
        "pmirl.experiments.figure_4_7",
        "Thesis Figure 4.7: per-subject weights and discounts in task 4.",
        needs_data=True,
        options=CUTOFFS,
    ),
    Experiment(
        "recovery",
        "pmirl.experiments.recovery",
        "Parameter recovery on synthetic subjects: errors and interval coverage.",
    ),
    Experiment(
        "calibration",
        "pmirl.experiments.calibration",
        "Simulation-based calibration of the hierarchical population model (Talts et al. 2018).",
        options=(
            Option("replicates", int, "Simulated data sets.", 100, field="sbc.replicates"),
            Option("quick", bool, "20 replicates of 2 subjects x 2 walks.", False),
        ),
    ),
):
    register(_experiment)


def get(name: str) -> Experiment:
    """The experiment called ``name``.

    Raises:
        ValueError: no such experiment (the message lists them).
    """
    if name not in EXPERIMENTS:
        raise ValueError(f"no experiment {name!r}; the registry has {sorted(EXPERIMENTS)}")
    return EXPERIMENTS[name]


def run(name: str, config=None, out: str | Path | None = None, progress: bool = True, **inputs):
    """Run the experiment ``name`` (:meth:`Experiment.run`)."""
    return get(name).run(config, out, progress, **inputs)


def experiments() -> Iterator[Experiment]:
    """Every registered experiment, in registration order."""
    return iter(tuple(EXPERIMENTS.values()))


# Combination rules (issue 10, helper G): the rules compared on walking data, and model recovery.
def _arbitration_quick(quick: bool) -> dict:
    fits = {"fits.folds": 3, "fits.n_starts": 1}
    return {**fits, "walks_per_trial": 1, "subject_cv": False} if quick else {}


LOO_DRAWS = 300
"""NUTS draws (and as many warmup steps) per chain of ``pmirl reproduce arbitration --loo``."""


def _arbitration_loo(loo: bool) -> dict:
    from pmirl.population.infer import Sampler

    return {"loo": Sampler(chains=2, warmup=LOO_DRAWS, draws=LOO_DRAWS)} if loo else {}


def _recovery_quick(quick: bool) -> dict:
    return (
        {"n_datasets": 1, "size.n_trials": 8, "fits.folds": 2, "fits.n_starts": 1} if quick else {}
    )


register(
    Experiment(
        "arbitration",
        "pmirl.experiments.arbitration",
        "How modules combine: sum, soft/hard scheduling, state-dependent weights, per task.",
        needs_data=True,
        options=(
            *CUTOFFS,
            folds_option("fits.folds"),
            Option(
                "rules",
                list[str],
                "Rules to compare (repeatable; default all).",
                field="fits.rules",
            ),
            Option("subject_cv", bool, "Cross-validate the per-subject fits too.", True),
            Option(
                "loo",
                bool,
                "PSIS-LOO per rule by NUTS, 2 chains (slow; needs the bayes extra).",
                False,
                fields=_arbitration_loo,
            ),
            Option(
                "loo_draws",
                int,
                f"NUTS draws (and as many warmup steps) per chain of --loo (default {LOO_DRAWS}).",
                fields=lambda n: {"loo.warmup": n, "loo.draws": n},
            ),
            Option(
                "quick",
                bool,
                "3 folds, 1 start, 1 walk, no per-subject CV.",
                False,
                fields=_arbitration_quick,
            ),
        ),
    )
)
register(
    Experiment(
        "arbitration-recovery",
        "pmirl.experiments.arbitration_recovery",
        "Model recovery of the combination rules: confusion matrix and parameter recovery.",
        options=(
            Option("datasets", int, "Synthetic data sets per rule.", 5, field="n_datasets"),
            Option(
                "trials", int, "Trials per data set (real study: 32).", 32, field="size.n_trials"
            ),
            Option(
                "quick",
                bool,
                "1 data set of 8 trials per rule, 2 folds.",
                False,
                fields=_recovery_quick,
            ),
        ),
    )
)
