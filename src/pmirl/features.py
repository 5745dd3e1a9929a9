"""Module features: the parameter-free geometry of a data set, computed once.

For every decision ``n``, action ``a`` and module instance (object) ``k``, ``distance[n, a, k]``
is the distance from the position that action ``a`` leads to, to object ``k``; ``present[n, k]``
says whether object ``k`` exists at decision ``n`` (a collected target is gone); ``module_of[k]``
names the module that object ``k`` belongs to. The model (:mod:`pmirl.model`) never computes
geometry: it only reads these arrays.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pmirl._arrays import aligned, axis_length, empty_aligned

ALIGNED_MIN_BYTES = 1 << 20
"""Distance arrays of at least this size are stored 64-byte aligned (:func:`pmirl._arrays.aligned`:
a copy where they are not), so that the objective's ``layout="shared"`` reads them in place."""


@dataclass(frozen=True)
class Features:
    """Distances from each action's outcome to each module instance.

    Attributes:
        distance: ``[N, A, K]`` float64 distances (any value where the object is absent). From
            1 MiB on, stored C-contiguous and 64-byte aligned (a copy of an array that is not),
            which the objective may then read in place (``Objective(layout="shared")``): treat
            it as read-only.
        present: ``[N, K]`` bool, whether object ``k`` exists at decision ``n``.
        module_of: ``[K]`` int, module index of each object, in ``range(len(module_names))``.
        module_names: names of the modules, e.g. ``("target", "obstacle", "path")``.
    """

    distance: np.ndarray
    present: np.ndarray
    module_of: np.ndarray
    module_names: tuple[str, ...]

    def __post_init__(self) -> None:
        distance = np.asarray(self.distance, dtype=np.float64)
        present = np.asarray(self.present, dtype=bool)
        module_of = np.asarray(self.module_of, dtype=np.int64)
        names = tuple(str(n) for n in self.module_names)
        if distance.ndim != 3:
            raise ValueError(f"distance must have shape [N, A, K], got shape {distance.shape}")
        n, _, k = distance.shape
        if present.shape != (n, k):
            raise ValueError(
                f"present must have shape [N, K] = {(n, k)} to match distance {distance.shape}, "
                f"got {present.shape}"
            )
        if module_of.shape != (k,):
            raise ValueError(f"module_of must have shape [K] = ({k},), got {module_of.shape}")
        if len(names) == 0:
            raise ValueError("module_names is empty: a model needs at least one module")
        if len(set(names)) != len(names):
            raise ValueError(f"module_names has duplicates: {names}")
        if k and (module_of.min() < 0 or module_of.max() >= len(names)):
            raise ValueError(
                f"module_of holds indices outside [0, {len(names) - 1}]: "
                f"min {module_of.min()}, max {module_of.max()}"
            )
        bad = np.isnan(distance) & present[:, None, :]
        if bad.any():
            n_bad = int(bad.any(axis=(1, 2)).sum())
            first = int(np.argwhere(bad)[0][0])
            raise ValueError(
                f"distance is NaN for a present object at {n_bad} decisions "
                f"(first: decision {first})"
            )
        if (distance[np.broadcast_to(present[:, None, :], distance.shape)] < 0).any():
            raise ValueError("distance holds negative values for present objects")
        if distance.nbytes >= ALIGNED_MIN_BYTES:
            distance = aligned(distance)
        object.__setattr__(self, "distance", distance)
        object.__setattr__(self, "present", present)
        object.__setattr__(self, "module_of", module_of)
        object.__setattr__(self, "module_names", names)

    n_decisions = axis_length("distance", 0, "N: decisions.")
    n_actions = axis_length("distance", 1, "A: actions per decision.")
    n_objects = axis_length("distance", 2, "O: object slots per decision.")

    @property
    def n_modules(self) -> int:
        return len(self.module_names)

    def subset(self, index: np.ndarray) -> Features:
        """The features of a subset of decisions (slice, boolean mask or integer index)."""
        rows = _rows(index, self.n_decisions)
        shape = rows.shape + self.distance.shape[1:]
        out = None
        if int(np.prod(shape)) * self.distance.itemsize >= ALIGNED_MIN_BYTES:
            out = empty_aligned(shape, self.distance.dtype)  # no second, aligned copy
        distance = np.take(self.distance, rows, axis=0, out=out, mode="wrap")  # rows checked
        return Features(distance, self.present[rows], self.module_of, self.module_names)

    def nearest(self) -> Features:
        """One instance per module: the nearest present object after each action.

        ``distance[n, a, m] = min_k distance[n, a, k]`` over present objects of module ``m``; a
        module with no present object is absent at that decision. Because this minimum does not
        depend on the parameters, the "nearest object" model is the "sum" model on these reduced
        features, which is how :mod:`pmirl.model` implements it.
        """
        n, a, _ = self.distance.shape
        m = self.n_modules
        out = np.zeros((n, a, m))
        present = np.zeros((n, m), dtype=bool)
        for module in range(m):
            cols = np.flatnonzero(self.module_of == module)
            if cols.size == 0:
                continue
            d = np.where(self.present[:, None, cols], self.distance[:, :, cols], np.inf)
            out[:, :, module] = d.min(axis=2)
            present[:, module] = self.present[:, cols].any(axis=1)
        out[~np.broadcast_to(present[:, None, :], out.shape)] = 0.0
        return Features(out, present, np.arange(m), self.module_names)


def _rows(index, n: int) -> np.ndarray:
    """Integer rows of a slice, a boolean mask (of length ``n``) or integers (within ``n``)."""
    if isinstance(index, slice):
        return np.arange(n)[index]
    index = np.asarray(index)
    if index.dtype == bool:
        if index.shape != (n,):
            raise IndexError(f"a boolean index needs shape ({n},), got {index.shape}")
        return np.flatnonzero(index)
    if not np.issubdtype(index.dtype, np.integer):
        raise IndexError(f"an index must be a boolean mask or integers, got {index.dtype}")
    if index.size and (index.min() < -n or index.max() >= n):
        raise IndexError(f"index out of range for {n} decisions")
    return index


def concatenate(parts: list[Features]) -> Features:
    """Stack the decisions of several feature sets (same actions, padding objects as absent)."""
    if not parts:
        raise ValueError("concatenate needs at least one Features")
    names = parts[0].module_names
    actions = parts[0].n_actions
    for p in parts:
        if p.module_names != names:
            raise ValueError(f"module names differ: {p.module_names} vs {names}")
        if p.n_actions != actions:
            raise ValueError(f"action counts differ: {p.n_actions} vs {actions}")
    # Pad each part's objects to a common per-module count so module_of is shared.
    counts = np.zeros((len(parts), len(names)), dtype=np.int64)
    for i, p in enumerate(parts):
        counts[i] = np.bincount(p.module_of, minlength=len(names))
    width = counts.max(axis=0)
    module_of = np.repeat(np.arange(len(names)), width)
    total = int(width.sum())
    distances, presents = [], []
    for p in parts:
        d = np.zeros((p.n_decisions, actions, total))
        pr = np.zeros((p.n_decisions, total), dtype=bool)
        for m in range(len(names)):
            src = np.flatnonzero(p.module_of == m)
            start = int(width[:m].sum())
            d[:, :, start : start + src.size] = p.distance[:, :, src]
            pr[:, start : start + src.size] = p.present[:, src]
        distances.append(d)
        presents.append(pr)
    return Features(np.concatenate(distances), np.concatenate(presents), module_of, names)


@dataclass(frozen=True)
class Demonstrations:
    """Expert (state, action) samples: features of each decision and the action taken.

    Attributes:
        features: the geometry of every decision.
        actions: ``[N]`` int, the action the expert took at each decision.
        groups: optional per-decision labels (e.g. ``subject``, ``trial``, ``task``), each ``[N]``,
            used for per-group fits and cross-validation.
    """

    features: Features
    actions: np.ndarray
    groups: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        actions = np.asarray(self.actions)
        n, a = self.features.n_decisions, self.features.n_actions
        if actions.shape != (n,):
            raise ValueError(f"actions must have shape [N] = ({n},), got {actions.shape}")
        if n and not np.issubdtype(actions.dtype, np.integer):
            raise ValueError(f"actions must be integer action indices, got dtype {actions.dtype}")
        actions = actions.astype(np.int64)
        if n and (actions.min() < 0 or actions.max() >= a):
            bad = int(np.flatnonzero((actions < 0) | (actions >= a))[0])
            raise ValueError(
                f"action index {actions[bad]} at decision {bad} is out of range [0, {a - 1}]"
            )
        groups = {}
        for key, value in self.groups.items():
            value = np.asarray(value)
            if value.shape != (n,):
                raise ValueError(f"group '{key}' must have shape ({n},), got {value.shape}")
            groups[key] = value
        object.__setattr__(self, "actions", actions)
        object.__setattr__(self, "groups", groups)

    def __len__(self) -> int:
        return self.features.n_decisions

    @property
    def shape(self) -> tuple[int]:
        """``(N,)``: one entry per decision (what scikit-learn counts as samples)."""
        return (len(self),)

    def __getitem__(self, key) -> Demonstrations:
        """The decisions selected by an integer array, a boolean mask or a slice.

        This is the indexing scikit-learn's cross-validation uses (``demos[index, ...]``), so
        a :class:`Demonstrations` can be passed as ``X`` to ``GridSearchCV`` and
        ``cross_validate``. One integer is refused (it would drop the decision axis): use
        ``demos[[i]]``.

        Raises:
            TypeError: an integer, or a key that is neither integers, booleans nor a slice.
            IndexError: an index out of range or a mask of the wrong length.
        """
        if isinstance(key, tuple):
            if len(key) != 2 or key[1] is not Ellipsis:
                raise IndexError("Demonstrations take one index: demos[index] or demos[index, ...]")
            key = key[0]
        if isinstance(key, int | np.integer):
            raise TypeError(f"demos[{key}]: index with a list or array, e.g. demos[[{key}]]")
        if not isinstance(key, slice):
            key = np.asarray(key)
            if key.size == 0:
                key = key.astype(np.int64)
            if key.ndim != 1 or not (key.dtype == bool or np.issubdtype(key.dtype, np.integer)):
                raise TypeError(
                    f"Demonstrations index must be a slice or a 1-d array of integers or "
                    f"booleans, got {key.dtype} array of shape {key.shape}"
                )
        return self.subset(key)

    def group_ids(self, *names: str) -> np.ndarray:
        """``[N]`` integer id of each decision's combination of the groups ``names``.

        E.g. ``demos.group_ids("subject", "trial")`` numbers the trials (trial numbers repeat
        between subjects), the ``groups`` that ``GroupKFold`` needs to keep a trial's
        decisions in one fold.

        Raises:
            ValueError: no names, or a name that is not among ``groups``.
        """
        missing = [n for n in names if n not in self.groups]
        if not names or missing:
            raise ValueError(
                f"group_ids needs names among the groups {sorted(self.groups)}, got {list(names)}"
            )
        labels = np.stack([np.asarray(self.groups[n]).astype(str) for n in names], axis=1)
        return np.unique(labels, axis=0, return_inverse=True)[1].reshape(-1).astype(np.int64)

    def subset(self, index: np.ndarray) -> Demonstrations:
        """The demonstrations at a subset of decisions (boolean mask or integer index)."""
        return Demonstrations(
            self.features.subset(index),
            self.actions[index],
            {k: v[index] for k, v in self.groups.items()},
        )
