"""The paper's simulation results (RA-L 2021 Tables I-III and the supplement's tables) as data, and the
experiment behind each table: which task, object split, regrasp costs and perception modes its columns use.

Values are (mean, standard error) as printed (None where the paper gives no number or no error); the
source is ../shared/seed/supplement_tables.md and the paper's LaTeX tables. Metric names are those of
gpp.evaluation.metrics.METRICS.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

from gpp.errors import GppError, unknown_name

Value = tuple[float, float | None]

# Perception modes of the ablation (issue 8): ground-truth segmentation and completion; ground-truth
# segmentation with learned completion; full perception; ground-truth segmentation without completion.
PERCEPTION_MODES = ("gt", "gt_seg", "full", "gt_seg_no_comp")
COST_LABELS = {
    "none": "No cost",
    "step": "Step",
    "gq": "GQ",
    "mc": "MC",
    "mc+gq": "MC+GQ",
    "cu": "CU",
    "sp": "SP",
}


@dataclasses.dataclass(frozen=True)
class PaperTable:
    """One results table of the paper: column labels and, per metric, one value (or None) per column."""

    id: str
    title: str
    episodes: int
    columns: tuple[str, ...]
    rows: Mapping[str, tuple[Value | None, ...]]
    source: str

    def __post_init__(self) -> None:
        for metric, values in self.rows.items():
            if len(values) != len(self.columns):
                raise ValueError(
                    f"{self.id}: row {metric} has {len(values)} values for {len(self.columns)} columns"
                )

    def value(self, column: str, metric: str) -> Value | None:
        """(mean, se) of a metric in a column, None if the paper has none."""
        if column not in self.columns:
            raise unknown_name("column", column, list(self.columns))
        values = self.rows.get(metric)
        return None if values is None else values[self.columns.index(column)]


def _row(text: str) -> tuple[Value | None, ...]:
    """'0.929+-0.008 0.767 -' -> ((0.929, 0.008), (0.767, None), None)."""
    out: list[Value | None] = []
    for cell in text.split():
        if cell == "-":
            out.append(None)
        elif "+-" in cell:
            mean, se = cell.split("+-")
            out.append((float(mean), float(se)))
        else:
            out.append((float(cell), None))
    return tuple(out)


# Row keys of the tables below -> metric names.
_ROW_NAMES = {
    "place": "place_execution_success",
    "found": "regrasp_plan_found",
    "antipodal": "grasp_antipodal",
    "stable": "temp_place_stable_geometric",
    "height5": "packing_height_5_cm",
    "length": "plan_length",
    "time": "regrasp_planning_time_s",
    "order": "order_correct",
    "upright": "longest_end_up",
}


def _table(id: str, title: str, episodes: int, columns: str, source: str, text: str) -> PaperTable:
    """Build a table from 'a | b | c' column labels and lines '<row key> <value> <value> ...'."""
    rows = {}
    for line in text.strip().splitlines():
        key, values = line.split(maxsplit=1)
        rows[_ROW_NAMES[key]] = _row(values)
    labels = tuple(c.strip() for c in columns.split("|"))
    return PaperTable(id, title, episodes, labels, rows, source)


_COSTS7 = "No cost | Step | GQ | MC | MC+GQ | CU | SP"
_COSTS6 = "No cost | Step | GQ | MC | CU | SP"
_ABLATION1 = (
    "GT seg & comp | GT seg (train) | GT seg (test-1) | Percep (train) | Percep (test-1) | GT seg, no comp"
)

PAPER_TABLES: dict[str, PaperTable] = {
    t.id: t
    for t in (
        _table(
            "packing_ablation_test1",
            "Packing, perception ablation (step + task cost), Test-1",
            200,
            _ABLATION1,
            "paper Table I; supplement",
            """
    place     0.929+-0.008 0.767+-0.013 0.747+-0.013 0.718+-0.014 0.710+-0.014 0.508+-0.046
    found     0.957+-0.006 0.882+-0.009 0.939+-0.007 0.879+-0.009 0.941+-0.007 0.100+-0.009
    antipodal 0.931+-0.007 0.779+-0.013 0.761+-0.013 0.755+-0.013 0.736+-0.013 0.563+-0.047
    stable    1.000+-0.000 0.769+-0.122 1.000+-0.000 0.828+-0.071 0.826+-0.081 0.500+-0.500
    height5   12.27+-0.315 12.36+-0.331 12.18+-0.306 12.37+-0.447 12.44+-0.307 -
    time      35.62+-1.103 38.46+-1.115 38.68+-1.141 35.76+-1.059 35.05+-1.077 15.86+-1.482
            """,
        ),
        _table(
            "packing_ablation_test2",
            "Packing, perception ablation (step + task cost), Test-2",
            200,
            "GT seg & comp | GT seg | Percep | GT seg, no comp",
            "supplement",
            """
    place     0.849+-0.011 0.459+-0.017 0.432+-0.017 0.304+-0.034
    found     0.878+-0.009 0.708+-0.013 0.718+-0.013 0.151+-0.010
    antipodal 0.854+-0.011 0.478+-0.017 0.457+-0.017 0.337+-0.036
    stable    1.000+-0.000 0.786+-0.114 0.167+-0.112 0.500+-0.500
    height5   8.894+-0.173 7.734+-0.408 11.68+-0.741 -
    time      36.85+-1.614 26.50+-0.891 25.22+-0.869 23.007+-2.145
            """,
        ),
        _table(
            "packing_costs_test1",
            "Packing, cost comparison (full perception), Test-1",
            230,
            _COSTS7,
            "paper Table II (top)",
            """
    place     0.651+-0.013 0.725+-0.012 0.748+-0.012 0.756+-0.012 0.787+-0.011 0.712+-0.013 0.779+-0.012
    antipodal 0.737+-0.011 0.751+-0.012 0.794+-0.011 0.811+-0.011 0.830+-0.010 0.743+-0.012 0.823+-0.010
    stable    0.784+-0.024 0.857+-0.097 0.845+-0.030 0.904+-0.028 0.883+-0.031 0.848+-0.054 0.959+-0.018
    length    2.665+-0.031 2.038+-0.008 2.293+-0.021 2.222+-0.019 2.201+-0.018 2.105+-0.013 2.233+-0.019
    time      4.904+-0.230 7.201+-0.393 84.56+-0.827 90.10+-0.892 126.5+-1.029 72.00+-0.835 86.61+-1.040
            """,
        ),
        _table(
            "packing_costs_test2",
            "Packing, cost comparison (full perception), Test-2",
            200,
            _COSTS7,
            "paper Table II (bottom)",
            """
    place     0.412+-0.017 0.417+-0.017 0.395+-0.017 0.458+-0.017 0.422+-0.017 0.429+-0.017 0.465+-0.017
    antipodal 0.484+-0.017 0.449+-0.017 0.450+-0.017 0.504+-0.017 0.472+-0.017 0.457+-0.017 0.518+-0.017
    stable    0.704+-0.051 0.714+-0.125 0.533+-0.075 0.750+-0.083 0.800+-0.082 0.778+-0.101 0.686+-0.080
    length    2.514+-0.036 2.094+-0.015 2.247+-0.024 2.167+-0.020 2.150+-0.019 2.118+-0.017 2.193+-0.022
    time      6.030+-0.237 8.484+-0.408 51.61+-1.113 58.56+-1.064 71.38+-1.333 50.92+-1.177 53.35+-1.159
            """,
        ),
        _table(
            "canonical_costs_test1",
            "Canonical placement, cost comparison (full perception), Test-1",
            2000,
            _COSTS7,
            "paper Table III (top)",
            """
    place     0.727+-0.010 0.777+-0.009 0.856+-0.008 0.852+-0.008 0.861+-0.008 0.830+-0.008 0.913+-0.006
    antipodal 0.833+-0.007 0.824+-0.009 0.906+-0.006 0.902+-0.006 0.908+-0.006 0.857+-0.008 0.951+-0.005
    stable    0.785+-0.015 0.623+-0.067 0.700+-0.031 0.852+-0.022 0.784+-0.030 0.885+-0.029 0.967+-0.012
    length    3.061+-0.029 2.079+-0.009 2.273+-0.016 2.286+-0.016 2.220+-0.014 2.157+-0.013 2.239+-0.015
    time      2.462+-0.061 6.413+-0.353 62.19+-0.326 117.6+-0.724 121.1+-0.577 54.88+-0.366 61.54+-0.900
            """,
        ),
        _table(
            "canonical_costs_test2",
            "Canonical placement, cost comparison (full perception), Test-2",
            2000,
            _COSTS7,
            "paper Table III (bottom)",
            """
    place     0.446+-0.011 0.535+-0.012 0.520+-0.012 0.543+-0.012 0.566+-0.012 0.533+-0.012 0.591+-0.011
    antipodal 0.585+-0.010 0.592+-0.011 0.612+-0.011 0.630+-0.011 0.650+-0.011 0.590+-0.011 0.674+-0.010
    stable    0.690+-0.021 0.555+-0.046 0.608+-0.030 0.717+-0.032 0.621+-0.034 0.671+-0.036 0.742+-0.027
    length    3.265+-0.035 2.323+-0.018 2.686+-0.025 2.501+-0.022 2.474+-0.021 2.419+-0.020 2.518+-0.023
    time      4.278+-0.156 14.84+-0.539 68.87+-0.657 99.36+-0.818 99.02+-0.819 60.05+-0.633 74.08+-0.732
            """,
        ),
        _table(
            "bottles_ablation",
            "Bottles, perception ablation",
            500,
            "GT seg & comp | GT seg (test) | Percep (test) | GT seg, no comp",
            "supplement",
            """
    place     0.970+-0.005 0.860+-0.011 0.826+-0.012 0.234+-0.053
    found     - - 0.984+-0.004 0.064
            """,
        ),
        _table(
            "bottles_costs",
            "Bottles, cost comparison (full perception)",
            500,
            _COSTS6,
            "supplement",
            """
    place     0.831+-0.012 0.824+-0.012 0.860+-0.011 0.867+-0.011 0.820+-0.012 0.877+-0.011
    antipodal 0.910+-0.009 0.903+-0.010 0.960+-0.006 0.958+-0.006 0.896+-0.010 0.966+-0.006
    time      1.378+-0.032 1.442+-0.045 31.98+-0.181 33.33+-0.458 30.55+-0.253 32.97+-0.259
            """,
        ),
        _table(
            "blocks_ablation",
            "Blocks, perception ablation (step cost)",
            200,
            "GT seg & comp | Percep (test)",
            "supplement",
            """
    place     1.000 0.936+-0.008
    order     0.911 0.743+-0.014
    upright   0.969 0.732+-0.014
            """,
        ),
        _table(
            "blocks_costs",
            "Blocks, cost comparison (full perception)",
            200,
            _COSTS6,
            "supplement",
            """
    place     0.888+-0.010 0.917+-0.009 0.982+-0.004 0.969+-0.005 0.916+-0.009 0.989+-0.003
    antipodal 0.950+-0.005 0.939+-0.008 0.999+-0.001 0.989+-0.003 0.934+-0.008 1.000+-0.000
    time      1.624+-0.015 2.420+-0.038 26.88+-0.141 41.40+-0.303 23.10+-0.189 10.62+-0.325
            """,
        ),
    )
}


# ------------------------------------------------------------------------------------------------ experiments


@dataclasses.dataclass(frozen=True)
class Column:
    """One configuration of an experiment: what the episode runner is asked to run for a table column."""

    label: str  # the paper's column label
    task: str
    split: str  # object split or task set (gpp.objects.sets)
    cost: str  # regrasp cost preset (gpp.costs)
    perception: str  # one of PERCEPTION_MODES

    def selector(self) -> dict[str, str]:
        """The config fields that identify this column's results (gpp.evaluation.results.matching)."""
        return {"task": self.task, "split": self.split, "cost": self.cost, "perception": self.perception}


@dataclasses.dataclass(frozen=True)
class Experiment:
    """The experiment behind one paper table: its columns and the t-tests the paper reports or claims."""

    table_id: str
    columns: tuple[Column, ...]
    pairs: tuple[tuple[str, str], ...]  # (treatment label, baseline label): is the treatment greater?
    tested_metrics: tuple[str, ...] = (
        "place_execution_success",
        "grasp_antipodal",
        "temp_place_stable_geometric",
    )

    @property
    def table(self) -> PaperTable:
        """The paper's numbers for this experiment."""
        return PAPER_TABLES[self.table_id]


def _cost_columns(task: str, split: str, costs: tuple[str, ...]) -> tuple[Column, ...]:
    return tuple(Column(COST_LABELS[c], task, split, c, "full") for c in costs)


_ALL_COSTS = ("none", "step", "gq", "mc", "mc+gq", "cu", "sp")
_SIX_COSTS = ("none", "step", "gq", "mc", "cu", "sp")
# The paper's hypothesis (Sec. VI-B): uncertainty-aware costs (MC, CU, SP) beat no cost, step and GQ.
_COST_PAIRS = tuple(
    (treatment, baseline)
    for treatment in ("SP", "MC", "MC+GQ", "CU")
    for baseline in ("No cost", "Step", "GQ")
)
_COST_PAIRS6 = tuple(pair for pair in _COST_PAIRS if "MC+GQ" not in pair)
_ABLATION_METRICS = ("place_execution_success", "regrasp_plan_found", "grasp_antipodal")


def _ablation(task: str, split: str, labels: dict[str, tuple[str, str]]) -> tuple[Column, ...]:
    return tuple(Column(label, task, s or split, "step", mode) for label, (mode, s) in labels.items())


EXPERIMENTS: dict[str, Experiment] = {
    e.table_id: e
    for e in (
        Experiment(
            "packing_ablation_test1",
            _ablation(
                "packing",
                "test1",
                {
                    "GT seg & comp": ("gt", ""),
                    "GT seg (train)": ("gt_seg", "train"),
                    "GT seg (test-1)": ("gt_seg", ""),
                    "Percep (train)": ("full", "train"),
                    "Percep (test-1)": ("full", ""),
                    "GT seg, no comp": ("gt_seg_no_comp", ""),
                },
            ),
            (
                ("GT seg & comp", "GT seg (test-1)"),
                ("GT seg (test-1)", "Percep (test-1)"),
                ("Percep (test-1)", "GT seg, no comp"),
            ),
            _ABLATION_METRICS,
        ),
        Experiment(
            "packing_ablation_test2",
            _ablation(
                "packing",
                "test2",
                {
                    "GT seg & comp": ("gt", ""),
                    "GT seg": ("gt_seg", ""),
                    "Percep": ("full", ""),
                    "GT seg, no comp": ("gt_seg_no_comp", ""),
                },
            ),
            (("GT seg & comp", "GT seg"), ("GT seg", "Percep"), ("Percep", "GT seg, no comp")),
            _ABLATION_METRICS,
        ),
        Experiment("packing_costs_test1", _cost_columns("packing", "test1", _ALL_COSTS), _COST_PAIRS),
        Experiment("packing_costs_test2", _cost_columns("packing", "test2", _ALL_COSTS), _COST_PAIRS),
        Experiment("canonical_costs_test1", _cost_columns("canonical", "test1", _ALL_COSTS), _COST_PAIRS),
        Experiment("canonical_costs_test2", _cost_columns("canonical", "test2", _ALL_COSTS), _COST_PAIRS),
        Experiment(
            "bottles_ablation",
            _ablation(
                "bottles",
                "bottles",
                {
                    "GT seg & comp": ("gt", ""),
                    "GT seg (test)": ("gt_seg", ""),
                    "Percep (test)": ("full", ""),
                    "GT seg, no comp": ("gt_seg_no_comp", ""),
                },
            ),
            (("GT seg & comp", "GT seg (test)"), ("Percep (test)", "GT seg, no comp")),
            ("place_execution_success", "regrasp_plan_found"),
        ),
        Experiment("bottles_costs", _cost_columns("bottles", "bottles", _SIX_COSTS), _COST_PAIRS6),
        Experiment(
            "blocks_ablation",
            _ablation("blocks", "blocks", {"GT seg & comp": ("gt", ""), "Percep (test)": ("full", "")}),
            (("GT seg & comp", "Percep (test)"),),
            ("place_execution_success", "order_correct", "longest_end_up"),
        ),
        Experiment("blocks_costs", _cost_columns("blocks", "blocks", _SIX_COSTS), _COST_PAIRS6),
    )
}

# `--table` names: the paper's table numbers and the supplement's tasks, each a group of table ids.
TABLE_GROUPS: dict[str, tuple[str, ...]] = {
    "1": ("packing_ablation_test1", "packing_ablation_test2"),
    "2": ("packing_costs_test1", "packing_costs_test2"),
    "3": ("canonical_costs_test1", "canonical_costs_test2"),
    "bottles": ("bottles_ablation", "bottles_costs"),
    "blocks": ("blocks_ablation", "blocks_costs"),
}


def resolve_tables(spec: str) -> list[str]:
    """Table ids named by `spec`: a group of TABLE_GROUPS ("1", "2", "3", "bottles", "blocks"), "all", a
    table id, or a comma-separated list of those. Unknown names raise GppError listing the valid ones."""
    ids: list[str] = []
    for name in (part.strip() for part in spec.split(",")):
        if name == "all":
            found = list(PAPER_TABLES)
        elif name in TABLE_GROUPS:
            found = list(TABLE_GROUPS[name])
        elif name in PAPER_TABLES:
            found = [name]
        else:
            raise unknown_name("table", name, ["all", *TABLE_GROUPS, *PAPER_TABLES])
        ids += [i for i in found if i not in ids]
    if not ids:
        raise GppError("no table named; valid tables: all, " + ", ".join([*TABLE_GROUPS, *PAPER_TABLES]))
    return ids
