"""Eq. 6 presets: w1 m - w2 sum log g_i - w3 sum log p_i + w4 c, with the weights of the reference code.

Each grasp and each temporary place enters the reference search twice (the pick and the place that use
a grasp; the place at and the pick from a temporary placement), hence the 0.5 on every per-grasp and
per-place cost: a planner adds `grasp_costs[g]` at both steps that use grasp g and `place_costs[p]` at
both steps that touch place p, and the plan's total is then exactly Eq. 6.
"""

from __future__ import annotations

import dataclasses

from gpp.errors import unknown_name

GRASP_ESTIMATORS = ("gq", "mc", "cu", "sp")
PLACE_ESTIMATORS = ("mc", "cu", "sp")


@dataclasses.dataclass(frozen=True)
class CostPreset:
    """One regrasp cost of the paper (Eq. 6).

    step: w1, added for every pick and every place.
    grasp, place: estimators of g_i / p_i whose -0.5 log terms are summed (empty: no such term).
    grasp_factor, place_factor: w2, w3 (the reference code's graspUncert/placeUncert/antipodal factors).
    task: w4 on the goal's task cost (0 in the reference code's cost comparisons; tasks may override).
    insignificant: tie-break / early-stop slack of the reference code.
    """

    name: str
    step: float
    grasp: tuple[str, ...] = ()
    place: tuple[str, ...] = ()
    grasp_factor: float = 1.0
    place_factor: float = 1.0
    task: float = 0.0
    insignificant: float = 1e-6  # reference code insignificantCost

    def __post_init__(self) -> None:
        for estimator in self.grasp:
            if estimator not in GRASP_ESTIMATORS:
                raise unknown_name("grasp estimator", estimator, GRASP_ESTIMATORS)
        for estimator in self.place:
            if estimator not in PLACE_ESTIMATORS:
                raise unknown_name("place estimator", estimator, PLACE_ESTIMATORS)
        if min(self.step, self.grasp_factor, self.place_factor, self.task) < 0:
            raise ValueError(f"cost preset {self.name!r}: weights must be non-negative")

    @property
    def needs_samples(self) -> bool:
        return "mc" in self.grasp or "mc" in self.place

    @property
    def needs_sp(self) -> bool:
        return "sp" in self.grasp or "sp" in self.place


PRESETS: dict[str, CostPreset] = {
    # reference code: every factor 0, insignificantCost 1e-6; the planner takes the first plan found
    "none": CostPreset("none", step=0.0, grasp_factor=0.0, place_factor=0.0),
    # regraspPlanStepCost 1
    "step": CostPreset("step", step=1.0, grasp_factor=0.0, place_factor=0.0),
    # antipodalCostFactor 1, step 0
    "gq": CostPreset("gq", step=0.0, grasp=("gq",), place_factor=0.0),
    # regraspPlanStepCost 1e-3, grasp/place uncertainty factors 1 (place_packing_mc_params.py)
    "mc": CostPreset("mc", step=1e-3, grasp=("mc",), place=("mc",)),
    # the MC and GQ terms summed
    "mc+gq": CostPreset("mc+gq", step=1e-3, grasp=("mc", "gq"), place=("mc",)),
    # segm/comp/grasp/place uncertainty factors 1, step 0
    "cu": CostPreset("cu", step=0.0, grasp=("cu",), place=("cu",)),
    # graspUncertCostFactor = placeUncertCostFactor = 1, step 0 (place_packing_sp_params.py)
    "sp": CostPreset("sp", step=0.0, grasp=("sp",), place=("sp",)),
}


def get_preset(name: str | CostPreset) -> CostPreset:
    """Look a preset up by name (case-insensitive); a CostPreset passes through. Unknown -> GppError."""
    if isinstance(name, CostPreset):
        return name
    key = str(name).strip().lower()
    if key not in PRESETS:
        raise unknown_name("cost", str(name), list(PRESETS))
    return PRESETS[key]


def preset_names() -> list[str]:
    """The valid preset names in the paper's order."""
    return list(PRESETS)
