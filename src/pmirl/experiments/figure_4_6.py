"""Thesis Figure 4.6: the log likelihood (eq. 2.5) over the reward weights, discounts fixed.

For each task the navigation model (:func:`pmirl.navigation.fit.navigation_model`: target,
obstacle, path; eta estimated) is first fitted to the pooled decisions of all subjects (as
Figure 4.4). Its discounts are then held at their fitted values and the log likelihood is
evaluated on a grid of *weights* (normalised rewards, ``|w_T| + |w_O| + |w_P| = 1``):

- x axis: the target weight ``w_T``; y axis: the obstacle weight's magnitude ``|w_O|``, with
  the obstacle weight negative (avoidance), ``w_O = -y``; the path weight is the rest,
  ``w_P = 1 - x - y``. ``region="triangle"`` (the default, the thesis's plot) keeps
  ``w_T >= 0, w_O <= 0, w_P >= 0``; ``region="diamond"`` also allows a negative target weight
  and a positive obstacle weight (x in [-1, 1], y = -w_O in [-1, 1], ``w_P = 1 - |x| - |y|``).
- eta: ``eta="profile"`` (default) maximises the likelihood over eta for every weight vector
  (the rewards are ``eta * w``, so this is the likelihood of the best reward *scale* for each
  direction); ``eta="fixed"`` holds eta at the pooled fit's value. Both surfaces are computed and
  written; the PNG ``figure-4.6.png`` shows the chosen one, ``figure-4.6-<other>.png`` the other.

The grid values are computed with the batched objective
(:meth:`pmirl.objective.Objective.batch`, one call per chunk of parameter vectors) of the model
with the discounts fixed (:class:`pmirl.modules.Module` ``fixed_discount``). The profile's eta
per weight vector comes from a safeguarded Newton iteration on the closed-form derivatives along
the ray ``eta -> eta * w`` (with the discounts fixed, Q is linear in the rewards, so
``d log L / d eta = sum_t (q_t[a_t] - E_p q_t)`` and ``d2 = -sum_t Var_p q_t <= 0``: the
likelihood is concave in eta and the Newton root is the maximum), bounded by
``eta <= eta_max / max_m |w_m|`` (the fitted model's reward box).

Concavity (the thesis: "with the discount factors fixed, the solution space is convex"): with
the discounts fixed the log likelihood is a multinomial logit in the rewards, hence concave in
``u = eta * w``; the fixed-eta surface is an affine slice of it (in each sign quadrant) and so
concave; the profile over eta is only quasi-concave in general (its upper level sets are
central projections of convex sets). Checked three ways and reported: second differences
along the grid lines of both surfaces, the eigenvalues of the Hessian in the rewards at random
points (discounts fixed), and the same with the discounts free (not jointly concave).

Marked on each panel: the grid's maximum (x), the fitted optimum (o, from the pooled fit:
``x = w_T``, ``y = -w_O``), the thesis's Figure 4.4 weights (*), and the joint 95% region of
the two weights with the discounts fixed (likelihood within ``chi2_2(0.95) / 2 = 3.0`` of the
maximum).
"""

from __future__ import annotations

import dataclasses
import textwrap
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from scipy.stats import chi2

from pmirl import report as _common
from pmirl.data.selection import DataSelection
from pmirl.data.trial import Trial
from pmirl.experiments.registry import ExperimentResult
from pmirl.navigation.decisions import NavigationConfig
from pmirl.navigation.simulate import THESIS_PARAMETERS
from pmirl.navigation.surface import (
    REGIONS,
    SurfaceSettings,
    task_surfaces,
    weights_to_axes,
)
from pmirl.report import fmt, markdown_table, write_csv, write_json

STEM = "figure-4.6"
ETA_MODES = ("profile", "fixed")
GRID_COLUMNS = (
    "task",
    "target_weight",
    "obstacle_weight",
    "path_weight",
    "x",
    "y",
    "ll_profile",
    "eta_profile",
    "ll_fixed_eta",
)


@dataclass
class Config(SurfaceSettings, DataSelection):
    """Settings of the Figure 4.6 reproduction (module docstring).

    Attributes (the trials', :class:`pmirl.data.selection.DataSelection`, and the surface's,
    :class:`pmirl.navigation.surface.SurfaceSettings`, among them):
        data: the data folder (vr-walking or table, :func:`pmirl.data.io.read_trials`);
            required unless trials are passed to :func:`run`.
        tasks: the tasks (one panel each; 4 make the thesis's 2x2).
        subjects: subjects to pool (None: all, the thesis).
        grid_step: spacing of the weight grid (0.02: 1326 points on the triangle).
        region: ``"triangle"`` (thesis signs) or ``"diamond"`` (either sign for target and
            obstacle weights).
        eta: the surface shown in ``figure-4.6.png``: ``"profile"`` (eta maximised per weight
            vector) or ``"fixed"`` (the pooled fit's eta).
        eta_max: bound of the fitted model's scaled rewards (``|eta * w_m| <= eta_max``).
        discount_bounds: bounds of the pooled fit's discounts (default the thesis's [0.1, 0.9],
            as :func:`pmirl.navigation.fit.navigation_model`).
        method / n_starts / seed: the pooled fit's optimizer (L-BFGS starts), and its seed.
        chunk: parameter vectors per batched call.
        n_concavity_points: random points of the Hessian checks.
        contour_drop: the region drawn: log likelihood within this of the maximum (default
            ``chi2_2(0.95) / 2``, a joint 95% region of the two plotted weights).
        navigation: how trajectories become decisions.
        drop_first / drop_last: samples cut from each trial (None: the format's default,
            vr-walking 5 and 15 as in the thesis).
        dpi: PNG resolution.
    """

    tasks: tuple[int, ...] = (1, 2, 3, 4)
    eta: str = "profile"
    seed: int = 0
    contour_drop: float = float(chi2.ppf(0.95, 2) / 2)
    navigation: NavigationConfig = field(default_factory=NavigationConfig)
    dpi: int = 120

    def __post_init__(self) -> None:
        DataSelection.__post_init__(self)
        super().__post_init__()
        if not self.tasks or len(set(self.tasks)) != len(self.tasks):
            raise ValueError(f"Config: tasks must be distinct and non-empty, got {self.tasks}")
        n = round(1.0 / self.grid_step) if self.grid_step > 0 else 0
        if not (0 < self.grid_step <= 0.5) or abs(n * self.grid_step - 1.0) > 1e-9:
            raise ValueError(
                f"Config: grid_step must be 1/n for an integer n >= 2, got {self.grid_step}"
            )
        if self.region not in REGIONS:
            raise ValueError(f"Config: region must be one of {REGIONS}, got {self.region!r}")
        if self.eta not in ETA_MODES:
            raise ValueError(f"Config: eta must be one of {ETA_MODES}, got {self.eta!r}")
        if self.chunk < 1 or self.n_concavity_points < 0:
            raise ValueError("Config: chunk must be >= 1 and n_concavity_points >= 0")
        if not self.contour_drop > 0:
            raise ValueError(f"Config: contour_drop must be positive, got {self.contour_drop}")

    def surface(self) -> SurfaceSettings:
        """The settings of :func:`pmirl.navigation.surface.task_surface`."""
        fields = {f.name for f in dataclasses.fields(SurfaceSettings)}
        return SurfaceSettings(**{k: getattr(self, k) for k in fields})


# ----- plot ------------------------------------------------------------------------------------


def _raster(grid: dict, values: np.ndarray) -> tuple[np.ndarray, list[float]]:
    i, j = grid["i"], grid["j"]
    n = int(max(np.abs(i).max(), np.abs(j).max()))
    low = int(min(i.min(), j.min()))
    size = n - low + 1
    image = np.full((size, size), np.nan)
    image[j - low, i - low] = values
    half = 0.5 / n
    extent = [low / n - half, 1 + half, low / n - half, 1 + half]
    return image, extent


def _ellipse(centre, cov: np.ndarray, level: float = 0.95, n: int = 100) -> np.ndarray:
    """``[n, 2]`` points of the ``level`` ellipse of a 2-D normal (for drawing)."""
    cov = np.asarray(cov, dtype=np.float64)
    if not np.isfinite(cov).all():
        return np.empty((0, 2))
    eig, vec = np.linalg.eigh(cov)
    radius = np.sqrt(chi2.ppf(level, 2) * np.maximum(eig, 0.0))
    angle = np.linspace(0.0, 2 * np.pi, n)
    circle = np.stack([np.cos(angle), np.sin(angle)], axis=1)
    return np.asarray(centre) + (circle * radius) @ vec.T


def _markers(ax, res: dict, best: dict, task: int, legend: bool) -> None:
    fit = res["fit"]
    size = 1.0 if legend else 0.6
    ax.plot(
        fit["x"],
        fit["y"],
        "o",
        mfc="none",
        mec="tab:blue",
        ms=11 * size,
        mew=1.8,
        label=f"fitted optimum ({fit['x']:.2f}, {fit['y']:.2f})" if legend else None,
    )
    ax.plot(
        best["x"],
        best["y"],
        "x",
        color="red",
        ms=8 * size,
        mew=2,
        label=f"grid maximum ({best['x']:.2f}, {best['y']:.2f})" if legend else None,
    )
    if task in THESIS_PARAMETERS:
        tx, ty = weights_to_axes(THESIS_PARAMETERS[task]["rewards"])
        ax.plot(
            tx,
            ty,
            "*",
            color="white",
            mec="k",
            ms=11 * size,
            label=f"thesis Fig. 4.4 ({tx:.2f}, {ty:.2f})" if legend else None,
        )


def _panel_layer(target, layers: dict, res: dict, best: dict, task: int, config, cmap, zoom):
    """One heatmap of a panel (the panel itself, or its zoom on the fitted optimum)."""
    from matplotlib.colors import LogNorm

    drop, axis, high, fit = layers["drop"], layers["axis"], layers["high"], res["fit"]
    shown = target.imshow(
        drop + 1.0,
        origin="lower",
        extent=layers["extent"],
        cmap=cmap,
        norm=LogNorm(1.0, high + 1.0),
        interpolation="nearest",
        aspect="equal",
    )
    levels = [v for v in (30.0, 300.0, 3000.0) if v < high]
    if levels and not zoom:
        lines = target.contour(axis, axis, drop, levels=levels, colors="white", linewidths=0.6)
        target.clabel(lines, fmt=lambda v: f"-{v:.0f}", fontsize=6)
    target.contour(axis, axis, drop, levels=[config.contour_drop], colors="cyan", linewidths=1.4)
    if layers["ellipse"].size:
        target.plot(
            layers["ellipse"][:, 0], layers["ellipse"][:, 1], "--", color="tab:blue", lw=1.0
        )
    _markers(target, res, best, task, legend=not zoom)
    if zoom:
        half = max(0.06, 4 * config.grid_step)
        target.set_xlim(fit["x"] - half, fit["x"] + half)
        target.set_ylim(fit["y"] - half, fit["y"] + half)
        target.tick_params(labelsize=6)
        target.set_title("zoom", fontsize=7, pad=2)
    return shown


def plot(results: dict[int, dict], config: Config, path: Path, mode: str) -> Path:
    """One heatmap per task (2x2 for four tasks) of the ``mode`` surface.

    The colour is the drop from the maximum, ``max - log L``, on a log scale (light = high
    likelihood), with contours at drops of 30, 300 and 3000 (white) and of ``contour_drop``
    (cyan, the joint 95% region of the grid). The inset zooms on the fitted optimum and draws
    the delta-method 95% ellipse of the two plotted weights (dashed, discounts fixed)."""
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    tasks = list(results)
    cols = 2 if len(tasks) > 1 else 1
    rows = int(np.ceil(len(tasks) / cols))
    fig = Figure(figsize=(6.0 * cols, 5.3 * rows), layout="constrained")
    FigureCanvasAgg(fig)
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    cmap = matplotlib.colormaps["magma_r"].with_extremes(bad="1.0")
    key = "ll_profile" if mode == "profile" else "ll_fixed_eta"
    opt_key = "optimum_profile" if mode == "profile" else "optimum_fixed_eta"
    n = round(1.0 / config.grid_step)
    for ax, task in zip(axes, tasks, strict=False):
        res = results[task]
        grid = res["grid"]
        values = np.asarray(res[key])
        top = float(values.max())
        drop, extent = _raster(grid, top - values)
        high = max(float(np.nanmax(drop)), 10.0)
        low = int(min(grid["i"].min(), grid["j"].min()))
        axis = np.arange(low, n + 1) / n
        best, fit = res[opt_key], res["fit"]
        ellipse = _ellipse([fit["x"], fit["y"]], np.asarray(fit["plane_covariance"]))
        box = [0.56, 0.36, 0.42, 0.36] if config.region == "triangle" else [0.7, 0.03, 0.28, 0.26]
        layers = {"drop": drop, "extent": extent, "high": high, "axis": axis, "ellipse": ellipse}
        for target, zoom in ((ax, False), (ax.inset_axes(box), True)):
            shown = _panel_layer(target, layers, res, best, task, config, cmap, zoom)
            if zoom:
                ax.indicate_inset_zoom(target, edgecolor="0.3")
        gam = ", ".join(f"{g:.2f}" for g in fit["discounts"])
        eta_text = "eta profiled" if mode == "profile" else f"eta fixed at {fit['eta']:.1f}"
        ax.set_title(
            f"Task {task} (N = {res['n_decisions']}): discounts fixed at [{gam}],\n"
            f"{eta_text}; max log L = {top:.1f}",
            fontsize=9,
        )
        ax.set_xlabel("target weight $w_T$", fontsize=9)
        ax.set_ylabel(
            "obstacle weight $|w_O|$  ($w_O \\leq 0$)"
            if config.region == "triangle"
            else "$-w_O$ (obstacle weight, sign flipped)",
            fontsize=9,
        )
        ax.tick_params(labelsize=8)
        ax.legend(loc="upper right", fontsize=7, framealpha=0.9)
        bar = fig.colorbar(shown, ax=ax, shrink=0.85)
        bar.set_label("max log L - log L  (+1, log scale)", fontsize=8)
        bar.ax.tick_params(labelsize=7)
        bar.ax.minorticks_off()  # a log colorbar's minor labels cost a second of layout
    for ax in axes[len(tasks) :]:
        ax.axis("off")
    title = (
        "Figure 4.6: log likelihood (eq. 2.5) over the weights [target, obstacle, path], "
        "path weight = 1 - |w_T| - |w_O|. Cyan: within "
        f"{config.contour_drop:.1f} of the grid maximum; dashed: delta-method 95% "
        "ellipse at the fit (discounts fixed)"
    )
    fig.suptitle("\n".join(textwrap.wrap(title, 75 * cols)), fontsize=10)
    path = Path(path)
    fig.savefig(path, dpi=config.dpi)
    return path


# ----- the experiment --------------------------------------------------------------------------


def _select(trials: list[Trial], config: Config) -> dict[int, list[Trial]]:
    out = {}
    for task in config.tasks:
        mine = [
            t
            for t in trials
            if t.task == task and (config.subjects is None or t.subject in config.subjects)
        ]
        if not mine:
            raise ValueError(
                f"no trials of task {task}"
                + (f" for subjects {config.subjects}" if config.subjects else "")
            )
        out[task] = mine
    return out


def _summary_rows(results: dict[int, dict]) -> list[list[str]]:
    rows = []
    for task, r in results.items():
        f, p, x = r["fit"], r["optimum_profile"], r["optimum_fixed_eta"]
        c = r["concavity"]
        rows.append(
            [
                str(task),
                str(r["n_decisions"]),
                "[" + ", ".join(fmt(v, 3) for v in f["weights"]) + "]",
                "[" + ", ".join(fmt(v, 3) for v in f["discounts"]) + "]",
                fmt(f["eta"], 1),
                "[" + ", ".join(fmt(v, 2) for v in p["weights"]) + "]",
                fmt(p["distance_to_fit"], 3),
                fmt(p["ll_minus_fit"], 2),
                "[" + ", ".join(fmt(v, 2) for v in x["weights"]) + "]",
                fmt(x["distance_to_fit"], 3),
                f"{c['grid_fixed_eta']['n_positive']}/{c['grid_fixed_eta']['n_triples']}",
                f"{c['grid_profile']['n_positive']}/{c['grid_profile']['n_triples']}",
                f"{c['hessian_rewards']['n_not_concave']}/{c['hessian_rewards']['n_points']}",
                f"{c['hessian_rewards_and_discounts']['n_not_concave']}/"
                f"{c['hessian_rewards_and_discounts']['n_points']}",
                ", ".join(f["at_bounds"]) or "none",
            ]
        )
    return rows


def _markdown(config: Config, results: dict[int, dict], wall: float) -> str:
    table = markdown_table(
        _summary_rows(results),
        [
            "task",
            "N",
            "fitted weights [T, O, P]",
            "fitted discounts",
            "fitted eta",
            "grid max (eta profiled)",
            "distance",
            "LL grid - fit",
            "grid max (eta fixed)",
            "distance",
            "convex triples, fixed eta",
            "convex triples, profile",
            "Hessian not NSD (rewards)",
            "Hessian not NSD (rewards+discounts)",
            "fit at bounds",
        ],
    )
    return (
        "# Figure 4.6: log likelihood over the weights, discounts fixed at the pooled fit\n\n"
        f"Region {config.region}, grid step {config.grid_step}; PNG shows eta {config.eta}. "
        "Weights [target, obstacle, path], |w| summing to 1; y axis |w_O| with w_O <= 0. "
        "Distance: between the grid maximum and the fitted optimum in the plot plane. "
        "'Convex triples' counts grid-line triples whose second difference is positive "
        "(violations of concavity) out of all; 'Hessian not NSD' counts random points where "
        "the Hessian of eq. 2.5 has a positive eigenvalue (rewards only: discounts fixed; "
        "rewards+discounts: all free).\n\n"
        f"{table}\n\nWall time {wall:.1f} s.\n"
    )


def run(
    config: Config | None, out: Path | str, progress: bool = True, trials: list[Trial] | None = None
) -> ExperimentResult:
    """Fit each task, evaluate the weight grid, write ``figure-4.6.{png,csv,json,md}``.

    Args:
        config: the settings (None: defaults; then ``trials`` must be given).
        out: output folder (created).
        progress: show a progress bar.
        trials: walking trials to use instead of reading ``config.data`` (e.g. simulated).

    Returns:
        The JSON content: ``config``, ``tasks`` (task -> fit, optima, concavity, consistency),
        ``wall_time_s`` and ``files``.
    """
    config = config or Config()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    by_task = _select(list(config.given_or_load(trials)[0]), config)
    with _common.progress(len(by_task), "Figure 4.6", progress) as advance:
        results = task_surfaces(by_task, config.navigation, config.surface(), config.seed, advance)
    other = "fixed" if config.eta == "profile" else "profile"
    rows = []
    for task, r in results.items():
        g = r["grid"]
        for k in range(g["x"].size):
            rows.append(
                {
                    "task": task,
                    "target_weight": g["weights"][k, 0],
                    "obstacle_weight": g["weights"][k, 1],
                    "path_weight": g["weights"][k, 2],
                    "x": g["x"][k],
                    "y": g["y"][k],
                    "ll_profile": r["ll_profile"][k],
                    "eta_profile": r["eta_profile"][k],
                    "ll_fixed_eta": r["ll_fixed_eta"][k],
                }
            )
    files = {
        "png": str(plot(results, config, out / f"{STEM}.png", config.eta)),
        f"png_{other}": str(plot(results, config, out / f"{STEM}-{other}-eta.png", other)),
        "csv": str(write_csv(out / f"{STEM}.csv", rows, GRID_COLUMNS)),
        "json": str(out / f"{STEM}.json"),
        "md": str(out / f"{STEM}.md"),
    }
    wall = time.perf_counter() - start
    (out / f"{STEM}.md").write_text(_markdown(config, results, wall))
    summary = {
        str(task): {
            k: v
            for k, v in r.items()
            if k not in ("grid", "ll_profile", "eta_profile", "ll_fixed_eta")
        }
        for task, r in results.items()
    }
    result = {
        "experiment": "figure-4.6",
        "config": asdict(config),
        "axes": {
            "x": "target weight w_T",
            "y": "-w_O (obstacle weight magnitude, w_O <= 0)",
            "path": "w_P = 1 - |x| - |y|",
        },
        "eta_shown": config.eta,
        "tasks": summary,
        "wall_time_s": wall,
        "files": files,
    }
    write_json(out / f"{STEM}.json", result)
    return ExperimentResult(STEM, result, files)
