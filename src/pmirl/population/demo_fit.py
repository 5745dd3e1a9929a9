"""The demo's hierarchical fit: the simulated study's population posterior beside the truth.

:func:`demo_posterior` is what ``pmirl demo`` runs after its maximum-likelihood fits: the
hierarchical model (:func:`pmirl.population.study.synthetic_posterior`) on one task of the
simulated study, with a reduced sampler (:data:`DEMO_SAMPLER`) so that the demo stays fast;
:func:`demo_lines` is its section of the demo report. Without the ``bayes`` extra (NumPyro,
ArviZ), in quick mode, or on given data (no truth to compare with) the section says why it
was skipped and the demo goes on.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable, Sequence
from pathlib import Path

from pmirl.report import fmt

DEMO_CHAINS, DEMO_WARMUP, DEMO_DRAWS = 2, 100, 100
"""The demo's quick look: 2 chains of 100 warm-up and 100 draws, started from the Laplace warm
start (dense mass matrix, as ``pmirl infer``), one chain after the other
(``chain_method="sequential"``). The demo runs it in a process that computes on one
thread (:mod:`pmirl.experiments.demo`); there the two chains' NUTS took ~20 s of its ~27 s on the
22-subject study, 2026-12-17. Vectorised chains step in lockstep until both trees are built,
so each pays for the deeper one: on two cores 49.7 CPU seconds against 39.3 one after the
other. The diagnostics are reported, not hidden (R-hat and ESS miss their thresholds at this
length). ``pmirl infer`` defaults to 4 x (1000 + 1000)."""


def bayes_available() -> bool:
    """Whether the ``bayes`` extra (NumPyro and ArviZ) is installed."""
    return all(importlib.util.find_spec(m) is not None for m in ("numpyro", "arviz"))


def skip_reason(truth: dict | None, quick: bool) -> str | None:
    """Why :func:`demo_posterior` would skip the fit (None: it runs)."""
    if truth is None:
        return "given data have no truth to compare with"
    if quick:
        return "quick mode (run the demo without --quick)"
    if not bayes_available():
        return "the bayes extra is not installed (pip install 'pmirl[bayes]')"
    return None


def demo_posterior(
    trials: Sequence,
    truth: dict | None,
    tasks: Sequence[int],
    out: Path,
    quick: bool,
    seed: int,
) -> dict:
    """The hierarchical fit of the demo's simulated study, or why it was skipped.

    Args:
        trials: the demo's trials.
        truth: the simulated study's truth (None for given data: skipped).
        tasks: the demo's tasks; the fit uses task 4 when present (every module matters),
            else the last.
        out: the demo's output folder (the fit writes to ``out/hierarchical``).
        quick: the demo's quick mode (skipped).
        seed: the sampler's seed.

    Returns:
        ``{"status": "ok", "task", "coverage", "summary", "files", "sampler"}`` or
        ``{"status": "skipped", "reason"}``.
    """
    reason = skip_reason(truth, quick)
    if reason is not None:
        return {"status": "skipped", "reason": reason}
    import warnings

    from pmirl.population.infer import DiagnosticsWarning, Sampler
    from pmirl.population.study import synthetic_posterior

    task = 4 if 4 in tasks else max(tasks)
    sampler = Sampler(
        chains=DEMO_CHAINS,
        warmup=DEMO_WARMUP,
        draws=DEMO_DRAWS,
        seed=seed,
        chain_method="sequential",
    )
    with warnings.catch_warnings():  # the diagnostics are reported in the section instead
        warnings.simplefilter("ignore", DiagnosticsWarning)
        result = synthetic_posterior(trials, truth, task, out / "hierarchical", sampler)
    return {
        "status": "ok",
        "task": task,
        "sampler": {"chains": DEMO_CHAINS, "warmup": DEMO_WARMUP, "draws": DEMO_DRAWS},
        **result,
    }


def demo_lines(section: dict | None, rel: Callable[[str | Path], str]) -> list[str]:
    """The report section of :func:`demo_posterior`'s result (``rel``: a path relative to the
    report)."""
    lines = ["## Hierarchical Bayesian fit (population posterior)", ""]
    if section is None or section["status"] != "ok":
        reason = "not run" if section is None else section["reason"]
        return lines + [f"Skipped: {reason}.", ""]
    s = section["sampler"]
    diag = section["summary"]["diagnostics"]
    problems = "; ".join(diag.get("problems", [])) or "none"
    lines += [
        f"A quick look, not a full fit: task {section['task']}, every subject's rewards and "
        f"discounts drawn from population distributions, sampled with NUTS ({s['chains']} "
        f"chains x ({s['warmup']} warm-up + {s['draws']} draws)); too short for reliable "
        "intervals (see the diagnostics below). For a full run use `pmirl infer DATA --task N "
        "--out DIR` (4 chains x (1000 + 1000)). Forest plot: posterior means and 95% intervals "
        "per subject, the population on top, the true values marked.",
        "",
        f"![hierarchical fit]({rel(section['files']['forest'])})",
        "",
        f"Subject parameters whose 95% interval covers the truth: "
        f"{fmt(100 * section['coverage'], 0)}% (`{rel(section['files']['truth'])}`). "
        f"Diagnostics: R-hat max {fmt(diag['r_hat_max'], 3)}, bulk ESS min "
        f"{fmt(diag['ess_bulk_min'], 0)}, divergences {diag['divergences']}; problems: "
        f"{problems}.",
        "",
    ]
    return lines
