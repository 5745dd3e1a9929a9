"""The one result type every optimizer returns, as a tidy table and as JSON.

:meth:`FitResult.to_frame` gives one row per module and parameter; :meth:`FitResult.save` and
:meth:`FitResult.load` write and read a JSON file holding everything needed to predict (the
model's modules and bounds, the parameter vector) and every reported number. Loading never
runs code (no pickle): a loaded result predicts exactly like the original, because JSON
floats are written with ``repr`` and read back bit for bit.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pmirl.features import Demonstrations, Features
from pmirl.model import ModularModel
from pmirl.modules import Module
from pmirl.report import to_jsonable, write_json
from pmirl.softmax import per_decision_log_likelihood

if TYPE_CHECKING:  # pandas loads in to_frame (~0.2 s of every command's start-up)
    import pandas as pd

RESULT_FORMAT = "pmirl.FitResult"
RESULT_VERSION = 1
FRAME_COLUMNS = (
    "module",
    "parameter",
    "value",
    "normalized",
    "fitted",
    "low",
    "high",
    "normalized_low",
    "normalized_high",
)
"""Columns of :meth:`FitResult.to_frame`."""


class SavedAsJson:
    """``save(path)`` and ``load(path)`` for a class with ``to_json_dict`` and
    ``from_json_dict(data, where)``: plain JSON files, nothing executed on loading."""

    def save(self, path: str | Path) -> Path:
        """Write ``self.to_json_dict()`` as JSON (atomically); returns the path."""
        return write_json(Path(path), self.to_json_dict())

    @classmethod
    def load(cls, path: str | Path):
        """Read an object written by :meth:`save`.

        Raises:
            ValueError: the file is missing, not JSON, or not a saved object of this class
                (naming the file).
        """
        return cls.from_json_dict(read_json(path), where=str(path))


def _per_module(key: str, doc: str) -> property:
    """A read-only ``FitResult`` property: ``key`` of the per-module (normalised) parameters."""

    def get(self: FitResult) -> np.ndarray:
        return self._normalized()[key]

    return property(get, doc=doc)


@dataclass
class FitResult(SavedAsJson):
    """What a fit found, in the same form for every optimizer.

    Attributes:
        model: the fitted model (its layout names ``params``).
        params: the best ``theta`` found.
        log_likelihood: eq. 2.5 at ``params``.
        objective: eq. 2.7 (log likelihood minus the L1 term) at ``params``.
        n_evaluations: parameter vectors evaluated (a population of P counts P).
        converged: whether the optimizer met its own stopping tolerance.
        message: the optimizer's stopping reason(s).
        wall_time: seconds spent.
        optimizer: ``"cmaes"`` or ``"lbfgs"``.
        n_decisions: number of decisions fitted.
        intervals: parameter name -> (low, high), where computed (see ``interval_method``).
        interval_method: how ``intervals`` were computed (e.g. "profile likelihood, 95%").
        extra: optimizer-specific details (restarts, per-start values...).
        not_identified: modules with no object at any fitted decision: their parameters do not
            enter the likelihood, so they were held fixed (reward 0) and are reported as NaN
            (None in JSON), never as a number (:func:`pmirl.fitting.unidentified_modules`).
    """

    model: ModularModel
    params: np.ndarray
    log_likelihood: float
    objective: float
    n_evaluations: int
    converged: bool
    message: str
    wall_time: float
    optimizer: str
    n_decisions: int
    intervals: dict[str, tuple[float, float]] = field(default_factory=dict)
    interval_method: str = ""
    extra: dict = field(default_factory=dict)
    not_identified: tuple[str, ...] = ()

    @property
    def parameters(self) -> dict[str, float]:
        """Fitted parameters by name (``"target.reward"``, ``"target.discount"``...)."""
        return self.model.named(self.params)

    def _normalized(self) -> dict:
        out = self.model.normalize(self.params)
        if self.not_identified:  # no data on these modules: no number (NaN), not the fixed 0
            hidden = np.isin(np.asarray(self.model.module_names), list(self.not_identified))
            for key in ("rewards", "normalized_rewards", "discounts", "radii"):
                out[key] = np.where(hidden, np.nan, np.asarray(out[key], dtype=np.float64))
        return out

    rewards = _per_module(
        "rewards", "Rewards per module as fitted (scaled by eta where eta is estimated)."
    )
    normalized_rewards = _per_module(
        "normalized_rewards",
        "Rewards per module with absolute values summing to 1 (always report these).",
    )
    discounts = _per_module("discounts", "Discount per module.")
    radii = _per_module("radii", "Object radius per module (m).")

    @property
    def eta(self) -> float:
        """Confidence on the normalised-reward scale (``normalized_rewards * eta``: the policy)."""
        return float(self._normalized()["eta"])

    @property
    def mean_log_likelihood(self) -> float:
        return self.log_likelihood / max(self.n_decisions, 1)

    def at_bounds(self, rtol: float = 1e-6) -> list[str]:
        """Names of parameters that ended on a bound (their intervals are one-sided)."""
        b = self.model.bounds
        span = np.maximum(b[:, 1] - b[:, 0], 1e-12)
        near = (np.abs(self.params - b[:, 0]) <= rtol * span) | (
            np.abs(self.params - b[:, 1]) <= rtol * span
        )
        return [n for n, hit in zip(self.model.parameter_names, near, strict=True) if hit]

    def to_dict(self) -> dict:
        """Every number of the result, JSON-ready."""
        names = self.model.module_names
        return {
            "optimizer": self.optimizer,
            "modules": list(names),
            "parameters": self.parameters,
            "normalized_rewards": dict(
                zip(names, map(float, self.normalized_rewards), strict=True)
            ),
            "discounts": dict(zip(names, map(float, self.discounts), strict=True)),
            "radii": dict(zip(names, map(float, self.radii), strict=True)),
            "eta": self.eta,
            "estimate_eta": self.model.estimate_eta,
            "log_likelihood": self.log_likelihood,
            "mean_log_likelihood": self.mean_log_likelihood,
            "objective": self.objective,
            "n_decisions": self.n_decisions,
            "n_evaluations": self.n_evaluations,
            "converged": self.converged,
            "message": self.message,
            "wall_time_s": self.wall_time,
            "at_bounds": self.at_bounds(),
            "intervals": {k: [float(v[0]), float(v[1])] for k, v in self.intervals.items()},
            "interval_method": self.interval_method,
            "not_identified": list(self.not_identified),
        }

    # ----- prediction ---------------------------------------------------------------------
    def q_values(self, features: Features) -> np.ndarray:
        """Q ``[N, A]`` of the fitted parameters (thesis eq. 2.1, 2.2)."""
        return self.model.q_values(self.params, features)

    def policy(self, features: Features) -> np.ndarray:
        """Action probabilities ``[N, A]`` of the fitted softmax policy (thesis eq. 2.3)."""
        return self.model.policy(self.params, features)

    def decision_log_likelihoods(self, demos: Demonstrations) -> np.ndarray:
        """``[N]`` log probability of each demonstrated action under the fitted policy (the
        terms of eq. 2.5); their sum on the fitted decisions is :attr:`log_likelihood`."""
        eta = float(self.model.unpack(self.model.check_theta(self.params))[3])
        return per_decision_log_likelihood(self.q_values(demos.features), demos.actions, eta)

    # ----- tidy table ---------------------------------------------------------------------
    def to_frame(self) -> pd.DataFrame:
        """One row per module and parameter, one row for eta (module ``""``), then one row per
        parameter of the model's combination rule (none for the sum; e.g. ``target.midpoint``,
        ``schedule.temperature``: module and parameter are the name split at its last dot).

        Columns (:data:`FRAME_COLUMNS`): ``module``, ``parameter`` (``reward``, ``discount``,
        ``radius``, ``eta``), ``value`` (as fitted: rewards scaled by eta where eta is
        estimated; eta on the normalised-reward scale), ``normalized`` (rewards with absolute
        values summing to 1; equal to ``value`` for the others), ``fitted`` (False for a
        parameter held fixed), and the interval ``low``/``high`` of ``value`` and
        ``normalized_low``/``normalized_high`` of ``normalized`` (NaN where not computed).
        Intervals are looked up by parameter name (``"target.reward"``, ``"eta"``; a
        ``"target.normalized_reward"`` interval fills the normalised columns); an interval
        without a row gets its own row (value NaN), so nothing is dropped.
        """
        norm = self._normalized()
        free = set(self.model.parameter_names)
        rows = {}
        for i, name in enumerate(self.model.module_names):
            values = {
                "reward": (norm["rewards"][i], norm["normalized_rewards"][i]),
                "discount": (norm["discounts"][i],) * 2,
                "radius": (norm["radii"][i],) * 2,
            }
            for kind, (value, normalized) in values.items():
                rows[name, kind] = _row(name, kind, value, normalized, f"{name}.{kind}" in free)
        eta = float(norm["eta"])
        rows["", "eta"] = _row("", "eta", eta, eta, self.model.estimate_eta)
        rows.update(self._rule_rows())
        for key, (low, high) in self.intervals.items():
            _attach_interval(rows, key, float(low), float(high))
        import pandas as pd

        return pd.DataFrame(list(rows.values()), columns=list(FRAME_COLUMNS))

    def _rule_rows(self) -> dict:
        """Rows of the combination rule's parameters (:mod:`pmirl.arbitration`), in
        ``model.parameter_names`` order: ``"target.midpoint"`` is module ``target``, parameter
        ``midpoint``; ``"schedule.temperature"`` is module ``schedule``. A not identified
        module's rule parameters are NaN, like its reward."""
        names = self.model.parameter_names[-len(self.model.rule_parameters(self.params)) or None :]
        values = np.asarray(self.model.rule_parameters(self.params), dtype=np.float64)
        rows = {}
        for name, value in zip(names if values.size else (), values, strict=True):
            module, _, kind = name.rpartition(".")
            value = np.nan if module in self.not_identified else value
            rows[module, kind] = _row(module, kind, value, value, True)
        return rows

    # ----- JSON ---------------------------------------------------------------------------
    def to_json_dict(self) -> dict:
        """Everything of the result, JSON-ready; :meth:`from_json_dict` is its inverse.

        ``extra`` is kept as JSON values (arrays become lists); non-finite numbers become None.
        """
        return to_jsonable(
            {
                "format": RESULT_FORMAT,
                "version": RESULT_VERSION,
                "model": model_to_dict(self.model),
                "params": [float(v) for v in self.params],
                "parameter_names": list(self.model.parameter_names),
                "log_likelihood": self.log_likelihood,
                "objective": self.objective,
                "n_evaluations": self.n_evaluations,
                "converged": self.converged,
                "message": self.message,
                "wall_time": self.wall_time,
                "optimizer": self.optimizer,
                "n_decisions": self.n_decisions,
                "intervals": {k: [float(v[0]), float(v[1])] for k, v in self.intervals.items()},
                "interval_method": self.interval_method,
                "extra": self.extra,
                "not_identified": list(self.not_identified),
                "summary": self.to_dict(),
            }
        )

    @classmethod
    def from_json_dict(cls, data: dict, where: str = "result") -> FitResult:
        """The result saved by :meth:`to_json_dict` (``where`` names it in errors).

        Raises:
            ValueError: not a saved result, another format version, or a missing or
                inconsistent entry.
        """
        check_saved(data, RESULT_FORMAT, RESULT_VERSION, where)
        with saved_entries(where):
            model = model_from_dict(data["model"])
            names = tuple(data["parameter_names"])
            if names != model.parameter_names:
                raise ValueError(
                    f"parameter_names {list(names)} do not match the model's "
                    f"{list(model.parameter_names)}"
                )
            params = model.check_theta(_floats(data["params"]))
            return cls(
                model=model,
                params=params,
                log_likelihood=_float(data["log_likelihood"]),
                objective=_float(data["objective"]),
                n_evaluations=int(data["n_evaluations"]),
                converged=bool(data["converged"]),
                message=str(data["message"]),
                wall_time=_float(data["wall_time"]),
                optimizer=str(data["optimizer"]),
                n_decisions=int(data["n_decisions"]),
                intervals={
                    k: (_float(lo), _float(hi)) for k, (lo, hi) in data["intervals"].items()
                },
                interval_method=str(data["interval_method"]),
                extra=dict(data["extra"]),
                not_identified=tuple(str(n) for n in data.get("not_identified", ())),
            )


def check_saved(data, name: str, version: int, where: str) -> None:
    """Raise unless ``data`` is a saved object of format ``name`` and ``version``.

    Raises:
        ValueError: naming ``where``, the format expected and the version found.
    """
    if not isinstance(data, dict) or data.get("format") != name:
        raise ValueError(f"{where}: not a saved {name} (no format {name!r})")
    if data.get("version") != version:
        raise ValueError(
            f"{where}: {name} format version {data.get('version')!r}; this pmirl reads "
            f"version {version}"
        )


@contextmanager
def saved_entries(where: str) -> Iterator[None]:
    """Turn a missing or malformed entry of a saved object into a ValueError naming ``where``."""
    try:
        yield
    except KeyError as error:
        raise ValueError(f"{where}: missing entry {error.args[0]!r}") from None
    except (TypeError, ValueError) as error:
        if str(error).startswith(where):
            raise
        raise ValueError(f"{where}: {error}") from None


def read_json(path: str | Path):
    """The JSON value in ``path``, with a clear error naming the file and line."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such file")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise ValueError(f"{path}:{error.lineno}: not valid JSON ({error.msg})") from None


def model_to_dict(model: ModularModel) -> dict:
    """Every setting of a model, JSON-ready (:func:`model_from_dict` inverts it): the modules
    (bounds, fixed values), the eta treatment and any other field (e.g. a combination rule)."""
    out = {}
    for spec in dataclasses.fields(model):
        value = getattr(model, spec.name)
        if spec.name == "modules":
            value = [dataclasses.asdict(m) for m in value]
        elif dataclasses.is_dataclass(value):
            value = dataclasses.asdict(value)
        out[spec.name] = value
    return to_jsonable(out)


def _dataclass_from_dict(cls: type, data: dict, what: str):
    """``cls(**data)`` with JSON lists back to tuples and a clear error for unknown fields."""
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(f"{what}: unknown field(s) {unknown}")
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()})


def model_from_dict(data: dict) -> ModularModel:
    """The :class:`ModularModel` of :func:`model_to_dict`; fields it lacks keep their defaults.

    Raises:
        ValueError: an unknown model or module field, or an invalid module.
    """
    specs = {f.name: f for f in dataclasses.fields(ModularModel)}
    unknown = sorted(set(data) - set(specs))
    if unknown:
        raise ValueError(f"model: unknown field(s) {unknown}")
    values = {}
    for name, value in data.items():
        if name == "modules":
            value = tuple(
                _dataclass_from_dict(Module, entry, f"module {entry.get('name')!r}")
                for entry in value
            )
        elif isinstance(value, dict):  # a dataclass field: its type is that of the default
            spec = specs[name]
            default = (
                spec.default_factory() if spec.default is dataclasses.MISSING else spec.default
            )
            value = _dataclass_from_dict(type(default), value, f"model {name}")
        values[name] = value
    return ModularModel(**values)


def _float(value) -> float:
    """A saved number (None stands for a non-finite one, which JSON cannot hold)."""
    return float("nan") if value is None else float(value)


def _floats(values) -> np.ndarray:
    return np.array([_float(v) for v in values], dtype=np.float64)


def _row(module: str, parameter: str, value, normalized, fitted: bool) -> dict:
    nan = float("nan")
    return {
        "module": module,
        "parameter": parameter,
        "value": float(value),
        "normalized": float(normalized),
        "fitted": bool(fitted),
        "low": nan,
        "high": nan,
        "normalized_low": nan,
        "normalized_high": nan,
    }


def _attach_interval(rows: dict, key: str, low: float, high: float) -> None:
    """Put the interval named ``key`` on its row of :meth:`FitResult.to_frame`."""
    module, _, kind = key.rpartition(".")
    if kind == "normalized_reward":
        row = rows.setdefault((module, "reward"), _row(module, "reward", np.nan, np.nan, True))
        row["normalized_low"], row["normalized_high"] = low, high
        return
    row = rows.setdefault((module, kind), _row(module, kind, np.nan, np.nan, True))
    row["low"], row["high"] = low, high
    if kind != "reward":
        row["normalized_low"], row["normalized_high"] = low, high
