"""Thesis Figure 4.2: sample efficiency of modular IRL against non-modular Bayesian IRL.

Section 4.1.2: a gridworld with 4 modules of 4 objects each; an expert acts on the modular Q
(eq. 2.1, 2.2: ``Q(s, a) = sum_m r_m gamma_m ** d_m(s')``, ``d_m`` the distance after the move to
module ``m``'s nearest object). Both learners see the same ``n`` expert state-action pairs;
"policy agreement" (:func:`pmirl.metrics.policy_agreement`) is the share of *all* states where the
learned policy's action is one of the true modular Q's best actions (ties count for any of them).

For every repetition (a fresh seeded random layout) and every sample size this draws ``n`` states
uniformly *with replacement* (so sizes above the number of states are allowed, and ``n`` samples
cover about ``S (1 - exp(-n / S))`` distinct states: 63 of 100 for ``n = 100``, 98 for ``400``),
asks the expert for its action in each, and fits four learners to the same samples:

- ``modular_fixed``: modular IRL recovering the rewards with the discounts fixed at the truth
  (:class:`pmirl.modules.Module` ``fixed_discount``), as the thesis did ("we make our modular IRL
  algorithm recover the same [as Bayesian IRL, i.e. rewards]"). With discounts fixed the Q is
  linear in the rewards and the log likelihood (eq. 2.5) is concave: one L-BFGS start suffices.
- ``modular_free``: modular IRL with rewards and discounts free (multi-start L-BFGS).
- ``birl``: Bayesian IRL (Ramachandran & Amir 2007, :mod:`pmirl.bayesian_irl`), one
  reward per state on the tabular gridworld MDP (:func:`pmirl.mdp.gridworld_mdp`, the same
  moves, discount ``birl_gamma``), Laplacian prior, PolicyWalk; its policy is the optimal policy of
  the posterior-mean reward (the paper's estimate).
- ``mce_irl``: Maximum Causal Entropy IRL (Ziebart 2010, :mod:`pmirl.gridworld.mce_irl`), a
  reward linear in one-hot state features on the same tabular MDP (discount ``mce_gamma``),
  fitted by L-BFGS on the causal likelihood of the samples with a Gaussian prior (precision
  ``mce_l2``); its policy is the argmax of the soft Q. pmirl's own implementation, not the
  ``imitation`` library's (docs/arbitration.md says why).

Conventions and choices (all in :class:`Config`):

- Greedy expert (default): the argmax of the true modular Q. Where several moves tie (4 moves and
  Manhattan distances: a corner, or two moves leading to cells equally far from every module),
  ``expert_ties="random"`` picks one of them uniformly (seeded), so the demonstrations carry no
  trace of the action order; ``"lowest"`` takes the lowest action index
  (:func:`pmirl.gridworld.layout.expert_demonstrations`'s rule).
- Reward scale: a greedy expert is the ``eta -> infinity`` limit of eq. 2.3, and its samples are
  (except at ties) perfectly explained by the true reward *direction*, so the likelihood keeps
  rising with the reward scale. The modular fits fix eta = 1 and bound each reward by
  ``modular_reward_bound`` (default 1000): with a tight bound (3 or 10) the maximiser sits in a
  corner of the box and its reward *ratios* are distorted (agreement stalls at 0.91-0.94 even
  with all states observed); with 1000 it reaches 1.0.
- BIRL's confidence ``birl_walk.alpha = 20``: with alpha = 1 the posterior hardly feels a
  deterministic expert (acceptance 0.8-0.9, agreement 0.8 at 400 samples); 20 to 50 give
  0.99-1.0 at 400 samples. Chains of 20,000 steps with 5,000 burn-in: the log posterior
  plateaus after 5,000-10,000 steps at 100 samples, and 80,000-step chains give the same
  agreement (0.82-0.90) as 20,000-step ones.
- Wall time per fit: ``wall_time_s`` is the whole fit. For the modular learners it includes
  building the :class:`pmirl.objective.Objective` and one warm-up evaluation of the gradient and
  the batch function (``compile_time_s``): that is where jit compilation happens, the first time
  a model and padded data shape are seen (:mod:`pmirl.objective` shares one compilation per
  model and :func:`pmirl.objective.padded_size`, so a run compiles a few times, in its first
  layout, and later fits cost milliseconds); ``fit_time_s`` is the rest (L-BFGS and the Q on all
  states).

CLI (the lead's ``pmirl reproduce figure-4.2``) maps onto :class:`Config` and :func:`run`.
Bayesian IRL runs much faster with single-threaded BLAS (``OPENBLAS_NUM_THREADS=1`` set before
NumPy is imported, see :mod:`pmirl.bayesian_irl`); this module does not set it.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from pmirl import report as _common
from pmirl._threads import single_threaded_blas
from pmirl.experiments.registry import ExperimentResult
from pmirl.gridworld.layout import (
    true_q,
)
from pmirl.gridworld.learners import (
    GridLearning,
    birl_mdp,
    derived_seed,
    expert_samples,
    first_reaching,
    fit_birl,
    fit_mce,
    fit_modular,
    make_layout,
    truth_model,
)
from pmirl.metrics import policy_agreement
from pmirl.parallel import map_units
from pmirl.report import markdown_table, spawn_seeds, write_csv, write_json
from pmirl.stats import mean_interval

#: Learners, in plotting order.
METHODS = ("modular_fixed", "modular_free", "birl", "mce_irl")
METHOD_LABELS = {
    "modular_fixed": "modular IRL (discounts fixed)",
    "modular_free": "modular IRL (discounts free)",
    "birl": "Bayesian IRL",
    "mce_irl": "MCE IRL",
}
CSV_COLUMNS = (
    "method",
    "n_samples",
    "mean_agreement",
    "ci_low",
    "ci_high",
    "std_agreement",
    "min_agreement",
    "n_repetitions",
    "mean_distinct_states",
    "mean_wall_time_s",
    "mean_compile_time_s",
    "mean_fit_time_s",
)
STEM = "figure-4.2"


@dataclass
class Config(GridLearning):
    """Settings of the Figure 4.2 reproduction (module docstring for the reasons).

    The fields of :class:`pmirl.gridworld.learners.GridLearning` (the world, the expert and
    the learners), and

    Attributes:
        sample_sizes: numbers of expert state-action pairs, drawn with replacement.
        n_repetitions: repetitions per size; each has its own random layout.
        seed: master seed (layouts, samples, tie-breaks, optimizer starts and chains).
        methods: which of :data:`METHODS` to run.
        threshold: the agreement whose first crossing (by the mean) is reported.
        level: coverage of the interval around each mean (Student t over repetitions).
        dpi: resolution of the PNG.
    """

    sample_sizes: tuple[int, ...] = (5, 10, 20, 50, 100, 200, 400)
    n_repetitions: int = 10
    seed: int = 0
    methods: tuple[str, ...] = METHODS
    threshold: float = 0.95
    level: float = 0.95
    dpi: int = 120

    def __post_init__(self) -> None:
        super().__post_init__()
        self.sample_sizes = tuple(int(n) for n in self.sample_sizes)
        self.methods = tuple(self.methods)
        if not self.sample_sizes or min(self.sample_sizes) < 1:
            raise ValueError(f"Config: sample sizes must be >= 1, got {self.sample_sizes}")
        if len(set(self.sample_sizes)) != len(self.sample_sizes):
            raise ValueError(f"Config: sample sizes repeat: {self.sample_sizes}")
        if self.n_repetitions < 1:
            raise ValueError(f"Config: n_repetitions must be >= 1, got {self.n_repetitions}")
        unknown = [m for m in self.methods if m not in METHODS]
        if unknown or not self.methods:
            raise ValueError(f"Config: unknown method(s) {unknown}; choose from {METHODS}")
        if not 0.0 < self.threshold <= 1.0 or not 0.0 < self.level < 1.0:
            raise ValueError("Config: threshold must lie in (0, 1] and level in (0, 1)")


# ----- summaries -------------------------------------------------------------------------------


def summarize(config: Config, records: list[dict]) -> list[dict]:
    """One row per method and sample size (:data:`CSV_COLUMNS`) from the per-fit records."""
    rows = []
    for method in config.methods:
        for n in config.sample_sizes:
            rec = [r for r in records if r["method"] == method and r["n_samples"] == n]
            if not rec:
                continue
            agree = np.array([r["agreement"] for r in rec])
            mean, _, lo, hi = mean_interval(agree, config.level, bounds=(0.0, 1.0))
            rows.append(
                {
                    "method": method,
                    "n_samples": n,
                    "mean_agreement": mean,
                    "ci_low": lo,
                    "ci_high": hi,
                    "std_agreement": float(agree.std(ddof=1)) if agree.size > 1 else 0.0,
                    "min_agreement": float(agree.min()),
                    "n_repetitions": int(agree.size),
                    "mean_distinct_states": float(np.mean([r["distinct_states"] for r in rec])),
                    "mean_wall_time_s": float(np.mean([r["wall_time_s"] for r in rec])),
                    "mean_compile_time_s": float(np.mean([r["compile_time_s"] for r in rec])),
                    "mean_fit_time_s": float(np.mean([r["fit_time_s"] for r in rec])),
                }
            )
    return rows


def reach_sizes(config: Config, rows: list[dict]) -> dict[str, int | None]:
    """Per method, the first sample size whose mean agreement reaches ``config.threshold``."""
    out = {}
    for method in config.methods:
        mine = [r for r in rows if r["method"] == method]
        out[method] = first_reaching(
            [r["n_samples"] for r in mine], [r["mean_agreement"] for r in mine], config.threshold
        )
    return out


def plot(config: Config, rows: list[dict], path: Path) -> Path:
    """Policy agreement against the number of samples (log x), mean and interval per method."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 4.4))
    FigureCanvasAgg(fig)  # Agg without touching pyplot's global backend
    ax = fig.subplots()
    styles = {
        "modular_fixed": ("C0", "o"),
        "modular_free": ("C2", "s"),
        "birl": ("C3", "^"),
        "mce_irl": ("C1", "D"),
    }
    for method in config.methods:
        mine = sorted((r for r in rows if r["method"] == method), key=lambda r: r["n_samples"])
        if not mine:
            continue
        n = np.array([r["n_samples"] for r in mine])
        color, marker = styles[method]
        ax.plot(
            n,
            [r["mean_agreement"] for r in mine],
            marker=marker,
            color=color,
            label=METHOD_LABELS[method],
        )
        ax.fill_between(
            n,
            [r["ci_low"] for r in mine],
            [r["ci_high"] for r in mine],
            color=color,
            alpha=0.2,
            linewidth=0,
        )
    ax.axhline(config.threshold, color="0.5", linestyle="--", linewidth=0.8)
    ax.set_xscale("log")
    ax.set_xticks(list(config.sample_sizes))
    ax.set_xticklabels([str(n) for n in config.sample_sizes])
    ax.minorticks_off()
    ax.set_ylim(0.0, 1.02)
    ax.set_xlabel("number of expert samples (state-action pairs, drawn with replacement)")
    ax.set_ylabel("policy agreement (all states)")
    ax.set_title(
        f"Figure 4.2: {config.size}x{config.size} grid, {config.n_modules} modules x "
        f"{config.n_objects} objects; mean and {config.level:.0%} interval over "
        f"{config.n_repetitions} layouts",
        fontsize=9,
    )
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=config.dpi)
    return path


def _markdown(config: Config, rows: list[dict], reach: dict, wall: float) -> str:
    table = markdown_table(
        [
            [
                METHOD_LABELS[r["method"]],
                str(r["n_samples"]),
                f"{r['mean_agreement']:.3f}",
                f"[{r['ci_low']:.3f}, {r['ci_high']:.3f}]",
                f"{r['mean_wall_time_s']:.2f}",
            ]
            for r in rows
        ],
        ["method", "samples", "mean agreement", f"{config.level:.0%} interval", "s per fit"],
    )
    reached = ", ".join(
        f"{METHOD_LABELS[m]}: {'never' if n is None else n}" for m, n in reach.items()
    )
    return (
        f"# Figure 4.2: modular IRL vs Bayesian and MCE IRL, policy agreement\n\n{table}\n\n"
        f"First sample size with mean agreement >= {config.threshold:.2f}: {reached}.\n\n"
        f"Total wall time {wall:.1f} s.\n"
    )


# ----- the work units --------------------------------------------------------------------------


@dataclass(frozen=True)
class LearningUnit:
    """One fit of the figure (a :func:`pmirl.parallel.map_units` work unit): ``method`` on
    repetition ``repetition``'s ``n_samples`` expert samples.

    Attributes:
        config: the settings.
        repetition: the repetition's index; rep_seed: its seed (layout, samples, fit).
        n_samples: the sample size.
        method: one of :data:`METHODS`.
    """

    config: Config
    repetition: int
    rep_seed: int
    n_samples: int
    method: str


def learning_units(config: Config) -> dict[tuple, LearningUnit]:
    """Every fit of the figure by ``(repetition, n_samples, method)``, in the records' order."""
    rep_seeds = spawn_seeds(config.seed, config.n_repetitions)
    return {
        (rep, n, method): LearningUnit(config, rep, int(rep_seed), n, method)
        for rep, rep_seed in enumerate(rep_seeds)
        for n in config.sample_sizes
        for method in config.methods
    }


@single_threaded_blas
def fit_unit(unit: LearningUnit, seed: int = 0, advance=None) -> dict:
    """The record of one :class:`LearningUnit`: its layout and samples drawn again from the
    repetition's seed (the same for every method), the learner fitted, its policy agreement.

    Every seed derives from ``unit.rep_seed`` (:func:`pmirl.gridworld.learners.derived_seed`);
    the work unit's ``seed`` is not used, so the records are the same wherever the unit runs.
    ``advance`` (in this process) names the fit on the progress bar and advances it. BLAS runs
    on one thread (:mod:`pmirl._threads`; PolicyWalk's tiny products only lose by more).
    """
    config, rep, n, method = unit.config, unit.repetition, unit.n_samples, unit.method
    if advance is not None:
        advance(
            0,
            description=f"{METHOD_LABELS[method]}, n={n}, layout {rep + 1}/{config.n_repetitions}",
        )
    layout_seed = derived_seed(unit.rep_seed, 0)
    layout = make_layout(config, layout_seed)
    model, theta = truth_model(config, layout)
    demos = expert_samples(config, layout, n, derived_seed(unit.rep_seed, 1, n))
    fit_seed = derived_seed(unit.rep_seed, 2, n)
    if method == "birl":
        res = fit_birl(config, birl_mdp(config), demos, fit_seed)
    elif method == "mce_irl":
        res = fit_mce(config, demos)
    else:
        res = fit_modular(config, layout, demos, method == "modular_free", fit_seed)
    q = res.pop("q")
    record = {
        "method": method,
        "repetition": rep,
        "layout_seed": layout_seed,
        "n_samples": n,
        "distinct_states": int(np.unique(demos.groups["state"]).size),
        "agreement": policy_agreement(true_q(layout, model, theta), q),
        **res,
    }
    if advance is not None:
        advance()
    return record


# ----- the experiment -------------------------------------------------------------------------


def run(config: Config | None, out: Path | str, progress: bool = True) -> ExperimentResult:
    """Run the Figure 4.2 reproduction and write ``figure-4.2.{png,csv,json,md}`` into ``out``.

    Every fit (repetition x sample size x method, :func:`learning_units`) is a work unit
    (:func:`pmirl.parallel.map_units`): in this process, one after another, or on the Dask
    cluster of an enclosing :func:`pmirl.parallel.cluster` block; the records are the same.

    Args:
        config: the settings (None: the defaults).
        out: output folder (created).
        progress: show a rich progress bar.

    Returns:
        The JSON content: ``config``, ``summary`` (rows of :data:`CSV_COLUMNS`), ``reach``
        (first size reaching ``threshold`` per method), ``records`` (every fit), ``wall_time_s``
        and ``files``.
    """
    config = config or Config()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    units = learning_units(config)
    with _common.progress(len(units), "Figure 4.2", progress) as advance:
        done = map_units(fit_unit, units, advance=advance, steps=dict.fromkeys(units, 1))
    records = list(done.values())
    rows = summarize(config, records)
    reach = reach_sizes(config, rows)
    wall = time.perf_counter() - start
    files = {
        "png": str(plot(config, rows, out / f"{STEM}.png")),
        "csv": str(write_csv(out / f"{STEM}.csv", rows, CSV_COLUMNS)),
        "json": str(out / f"{STEM}.json"),
        "md": str(out / f"{STEM}.md"),
    }
    (out / f"{STEM}.md").write_text(_markdown(config, rows, reach, wall))
    result = {
        "experiment": "figure-4.2",
        "config": asdict(config),
        "methods": {m: METHOD_LABELS[m] for m in config.methods},
        "summary": rows,
        "reach": {"threshold": config.threshold, "first_size": reach},
        "records": records,
        "wall_time_s": wall,
        "files": files,
    }
    write_json(out / f"{STEM}.json", result)
    return ExperimentResult(STEM, result, files)
