"""Simulation-based calibration of the hierarchical population model (Talts et al. 2018).

The states are those of a small synthetic walking study (:class:`pmirl.navigation.synthetic.
StudySize`: ``size.n_subjects`` subjects, ``size.n_trials`` walks each, one task); every replicate
draws population means, spreads and subjects from the prior, draws the actions at those states
from the subjects' softmax policies (eq. 2.3), samples the posterior with NUTS and ranks the
truth among the thinned draws (:func:`pmirl.population.calibration.run_sbc`).

Outputs (``out/``): ``calibration.json`` (settings, per-quantity chi-square p-values and
coverages of the 50% and 90% intervals, the overall test), ``calibration.csv`` (one row per
quantity) and ``calibration-ranks.png`` (rank histograms with the 99% band of uniform ranks).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path

from pmirl._checks import check_master_seed
from pmirl.experiments.registry import ExperimentResult
from pmirl.navigation.decisions import decisions
from pmirl.navigation.fit import navigation_model
from pmirl.navigation.synthetic import StudySize
from pmirl.population.calibration import SBCSettings, rank_statistics, run_sbc

__all__ = ["Config", "SBCSettings", "run"]
from pmirl.population.data import population_data
from pmirl.population.figures import rank_histograms
from pmirl.report import progress as progress_bar
from pmirl.report import to_jsonable, write_csv, write_json

NAME = "calibration"


def _size() -> StudySize:
    return StudySize(n_subjects=3, n_trials=3)


@dataclass(frozen=True)
class Config:
    """Settings of the calibration run.

    Args:
        seed: master seed (the walks, the prior draws, the actions, NUTS; ``sbc.seed`` is set
            to it, and a different ``sbc.seed`` is refused).
        size: the synthetic study whose states are kept (:class:`StudySize`: subjects per data
            set, walks per subject; their actions are redrawn in every replicate).
        task: the task whose thesis parameters drive the walks that give the states.
        modules: the model's modules.
        sbc: replicates, NUTS per replicate (one chain) and the thinning of the ranks
            (:class:`pmirl.population.calibration.SBCSettings`).
        quick: a reduced run (20 replicates, 2 subjects x 2 walks, 150 + 200 steps).
    """

    seed: int = 0
    size: StudySize = field(default_factory=_size)
    task: int = 4
    modules: tuple[str, ...] = ("target", "obstacle", "path")
    sbc: SBCSettings = field(default_factory=SBCSettings)
    quick: bool = False

    def __post_init__(self) -> None:
        check_master_seed("sbc.seed", self.sbc.seed, SBCSettings().seed, self.seed, "Config")
        object.__setattr__(self, "sbc", dataclasses.replace(self.sbc, seed=self.seed))

    def effective(self) -> Config:
        """The config actually run (``quick`` replaces the sizes)."""
        if not self.quick:
            return self
        nuts = dataclasses.replace(self.sbc.nuts, warmup=150, draws=200)
        sbc = dataclasses.replace(self.sbc, replicates=20, nuts=nuts, thin=4)
        size = dataclasses.replace(self.size, n_subjects=2, n_trials=2)
        return dataclasses.replace(self, size=size, sbc=sbc)


def run(config: Config | None = None, out: str | Path = "results/calibration", progress=True):
    """Run the calibration; write its JSON, CSV and figure to ``out``."""
    config = (config or Config()).effective()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    trials, _ = config.size.simulate(config.task, config.seed)
    navigation, _ = decisions(trials)
    data = population_data(navigation.demos)
    model = navigation_model(modules=config.modules)
    with progress_bar(config.sbc.replicates, "calibration", enabled=progress) as advance:
        result = run_sbc(data, model, config.sbc, progress=advance)
    stats = rank_statistics(result)
    rows = [{"quantity": k, **v} for k, v in stats["per_quantity"].items()]
    files = {
        "csv": write_csv(out / "calibration.csv", rows),
        "png": rank_histograms(result["ranks"], result["L"], out / "calibration-ranks.png"),
    }
    summary = {
        "config": dataclasses.asdict(config),
        "n_decisions": len(data),
        "L": result["L"],
        "overall": stats["overall"],
        "per_quantity": stats["per_quantity"],
        "divergences": result["divergences"],
        "wall_time_s": time.perf_counter() - start,
    }
    files["json"] = write_json(out / "calibration.json", to_jsonable(summary))
    return ExperimentResult(NAME, to_jsonable(summary), files)
