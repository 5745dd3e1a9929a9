"""Module specifications: the named, bounded parameters of each module (thesis section 2.2).

A module is one sub-task (collect targets, avoid obstacles, follow the path). Its Q function for an
action is ``reward * discount ** max(0, distance - radius)`` (thesis eq. 2.2 and Figure 2.1), with
``distance`` measured from the position the action leads to, to the module's object. ``objects``
chooses how a module with several objects (instances) combines them:

- ``"nearest"``: only the nearest present object counts (the thesis's agent, section 4.1.1);
- ``"sum"``: every present object contributes its own term.
"""

from __future__ import annotations

from dataclasses import dataclass

OBJECT_MODES = ("nearest", "sum")


@dataclass(frozen=True)
class Module:
    """One module and the bounds of its parameters.

    Args:
        name: the module's name; must match a name in the features' ``module_names``.
        reward_bounds: bounds of the reward. With ``estimate_eta`` the model scales these by its
            ``eta_max`` (see :class:`pmirl.model.ModularModel`).
        discount_bounds: bounds of the discount, within [0, 1].
        radius_bounds: bounds of the radius, or None to fix the radius at ``radius``.
        radius: the fixed radius when ``radius_bounds`` is None.
        objects: ``"nearest"`` or ``"sum"`` (module docstring).
        fixed_discount: if given, the discount is held at this value and not fitted.
        fixed_reward: if given, the reward is held at this value and not fitted.
    """

    name: str
    reward_bounds: tuple[float, float] = (-1.0, 1.0)
    discount_bounds: tuple[float, float] = (0.0, 1.0)
    radius_bounds: tuple[float, float] | None = None
    radius: float = 0.0
    objects: str = "nearest"
    fixed_discount: float | None = None
    fixed_reward: float | None = None

    def __post_init__(self) -> None:
        if not self.name:
            raise ValueError("a module needs a non-empty name")
        lo, hi = self.reward_bounds
        if not lo <= hi:
            raise ValueError(
                f"module '{self.name}': reward bounds {self.reward_bounds} are reversed"
            )
        lo, hi = self.discount_bounds
        if not 0.0 <= lo <= hi <= 1.0:
            raise ValueError(
                f"module '{self.name}': discount bounds {self.discount_bounds} must lie in [0, 1]"
            )
        if self.fixed_discount is not None and not 0.0 <= self.fixed_discount <= 1.0:
            raise ValueError(
                f"module '{self.name}': discount {self.fixed_discount} is outside [0, 1]"
            )
        if self.radius_bounds is not None:
            lo, hi = self.radius_bounds
            if not 0.0 <= lo <= hi:
                raise ValueError(
                    f"module '{self.name}': radius bounds {self.radius_bounds} "
                    "must be 0 <= lo <= hi"
                )
        if self.radius < 0:
            raise ValueError(f"module '{self.name}': radius {self.radius} is negative")
        if self.objects not in OBJECT_MODES:
            raise ValueError(
                f"module '{self.name}': objects must be one of {OBJECT_MODES}, got '{self.objects}'"
            )

    def free_parameters(self) -> list[tuple[str, tuple[float, float]]]:
        """(kind, bounds) of each fitted parameter of this module, in vector order."""
        out: list[tuple[str, tuple[float, float]]] = []
        if self.fixed_reward is None:
            out.append(("reward", tuple(map(float, self.reward_bounds))))
        if self.fixed_discount is None:
            out.append(("discount", tuple(map(float, self.discount_bounds))))
        if self.radius_bounds is not None:
            out.append(("radius", tuple(map(float, self.radius_bounds))))
        return out
