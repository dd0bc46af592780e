"""The SID paper's tables and stated orderings, as data (the SID paper, Tables I–III and its appendix).

Numbers are success rates in % over 50 real-robot trials (Tables I–III). ``None`` is the paper's
"N/A" (Ret-BC, MT3 and SID are not evaluated in ID in Table I). Methods are named by our registry
names; ``pi0.5`` has no reimplementation here (a VLA co-trained on proprietary robot data, nothing
to train from scratch on this machine), so its column always reads "—" with that reason.
"""

from __future__ import annotations

from dataclasses import dataclass

TASKS = ("open_drawer", "pour_water", "hang_tape", "hang_cup", "pnp_box", "multi_pnp_box")  # Table I's column order
METHODS = ("act", "dp3", "pi0.5", "ret-bc", "mt3", "sid-open", "sid-closed")
PAPER_LABEL = {"act": "ACT", "dp3": "DP3", "pi0.5": "π0.5", "ret-bc": "Ret-BC", "mt3": "MT3", "sid-open": "SID-O",
               "sid-closed": "SID-C", "expert": "Expert",
               # our variants, named as rows of the paper's tables (the tables add each row's perception)
               "act-te": "ACT-TE", "sid-closed-icp": "SID-C", "sid-closed-noaug": "SID-C w/o aug",
               "sid-open-noaug": "SID-O w/o aug", "sid-closed-nofield": "SID-C w/o field",
               "sid-closed-noprogress": "SID-C w/o progress input"}
PERCEPTION_LABEL = {"noisy-oracle": "noisy-oracle pose", "icp": "ICP pose", "rgb": "RGB images",
                    "global-cloud": "global point cloud", "privileged-state": "privileged sim state"}


def method_label(method: str, perceptions: set[str] | frozenset[str] = frozenset()) -> str:
    """A method's name in a table or figure, with the perception its records declare: a row named by
    the paper's label alone says nothing about how its poses were obtained."""
    seen = sorted(set(perceptions) - {"None", "n/a", ""})
    return PAPER_LABEL.get(method, method) + "".join(f" · {PERCEPTION_LABEL.get(p, p)}" for p in seen)


NOT_REIMPLEMENTED = {"pi0.5": "not reimplemented (VLA pretrained on non-public data)"}
TRAINING_DEMOS = {"act": 100, "dp3": 100, "pi0.5": 100, "ret-bc": 10, "mt3": 10, "sid-open": 2, "sid-closed": 2}
ID_TRAINED = ("act", "dp3", "pi0.5")  # evaluated @id in dynamic and clutter (paper, Q2; docs/design.md §6)


@dataclass(frozen=True)
class PaperTable:
    key: str  # file stem under results/tables/
    title: str
    columns: tuple[tuple[str, str], ...]  # (task, setting) per column
    numbers: dict[str, dict[tuple[str, str], int | None]]  # method → (task, setting) → %

    @property
    def tasks(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(t for t, _ in self.columns))

    @property
    def settings(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(s for _, s in self.columns))


def _static(rows: dict[str, list[int | None]]) -> dict:
    cols = [(t, s) for t in TASKS for s in ("id", "ood")]
    return {m: dict(zip(cols, v, strict=True)) for m, v in rows.items()}


_NA = None
TABLE_I = PaperTable(
    "table1_static", "Table I: static setting, ID and OOD placements",
    tuple((t, s) for t in TASKS for s in ("id", "ood")),
    _static({
        "act": [82, 0, 68, 0, 62, 0, 52, 0, 56, 0, 18, 0],
        "dp3": [86, 10, 74, 6, 56, 2, 46, 4, 72, 12, 24, 0],
        "pi0.5": [92, 14, 82, 4, 84, 6, 78, 6, 76, 10, 64, 0],
        "ret-bc": [_NA, 56, _NA, 54, _NA, 36, _NA, 62, _NA, 44, _NA, 36],
        "mt3": [_NA, 76, _NA, 78, _NA, 46, _NA, 74, _NA, 58, _NA, 52],
        "sid-open": [_NA, 90, _NA, 86, _NA, 82, _NA, 86, _NA, 84, _NA, 82],
        "sid-closed": [_NA, 92, _NA, 90, _NA, 88, _NA, 90, _NA, 92, _NA, 86],
    }),
)

_DYN_TASKS = ("hang_tape", "hang_cup", "pnp_box", "pour_water")
TABLE_II = PaperTable(
    "table2_dynamic", "Table II: dynamic setting (external disturbances)",
    tuple((t, "dynamic") for t in _DYN_TASKS),
    {m: {(t, "dynamic"): v for t, v in zip(_DYN_TASKS, vals, strict=True)} for m, vals in {
        "act": [6, 2, 2, 4], "dp3": [14, 8, 10, 10], "pi0.5": [80, 68, 74, 78], "ret-bc": [12, 4, 8, 6],
        "mt3": [4, 0, 2, 2], "sid-open": [44, 36, 52, 40], "sid-closed": [84, 88, 86, 82]}.items()},
)

_CLU_TASKS = ("hang_cup", "pnp_box")
TABLE_III = PaperTable(
    "table3_clutter", "Table III: cluttered scenes (distractor objects)",
    tuple((t, "clutter") for t in _CLU_TASKS),
    {m: {(t, "clutter"): v for t, v in zip(_CLU_TASKS, vals, strict=True)} for m, vals in {
        "act": [42, 44], "dp3": [24, 28], "pi0.5": [72, 74], "ret-bc": [58, 40], "mt3": [72, 54],
        "sid-open": [86, 84], "sid-closed": [88, 90]}.items()},
)

TABLES = {t.key: t for t in (TABLE_I, TABLE_II, TABLE_III)}
TABLE_FOR_SETTING = {"id": TABLE_I, "ood": TABLE_I, "dynamic": TABLE_II, "clutter": TABLE_III}
TABLE_ALIASES = {"I": "table1_static", "II": "table2_dynamic", "III": "table3_clutter"}


def paper_stream(method: str, setting: str) -> str:
    """The episode stream a paper-table cell is read from (docs/design.md §6's paper rule)."""
    if setting in ("id", "ood"):
        return setting
    return "id" if method in ID_TRAINED else "workspace"


@dataclass(frozen=True)
class Claim:
    """An ordering the paper states: ``better`` succeeds more often than ``worse`` in ``setting``,
    checked on paired episodes of ``stream`` (per task and pooled over the tasks)."""

    better: str
    worse: str
    setting: str
    stream: str
    source: str  # where the paper says it

    @property
    def text(self) -> str:
        return f"{PAPER_LABEL.get(self.better, self.better)} > {PAPER_LABEL.get(self.worse, self.worse)} in {self.setting}@{self.stream}"


CLAIMS = (
    Claim("sid-open", "act", "ood", "ood", "Q1: all baselines other than MT3 and Ret-BC degrade in OOD; SID stays robust"),
    Claim("sid-open", "dp3", "ood", "ood", "Q1"),
    Claim("sid-closed", "mt3", "ood", "ood", "Q1: SID consistently surpasses MT3 and Ret-BC"),
    Claim("sid-closed", "ret-bc", "ood", "ood", "Q1"),
    Claim("sid-open", "mt3", "ood", "ood", "Q1"),
    Claim("sid-closed", "sid-open", "ood", "ood", "Q1: SID-closed consistently outperforms SID-open"),
    Claim("sid-closed", "sid-open", "dynamic", "workspace", "Q2: SID-closed remains robust in approach and execution"),
    Claim("ret-bc", "mt3", "dynamic", "workspace", "Q2: Ret-BC performs relatively better than MT3"),
    Claim("sid-closed", "dp3", "dynamic", "id", "Table II (paired on @id, where DP3 is evaluated)"),
    Claim("sid-closed", "act", "dynamic", "id", "Table II (paired on @id)"),
    Claim("sid-closed", "dp3", "clutter", "id", "Q3: baselines without target segmentation degrade in clutter"),
    Claim("sid-closed", "act", "clutter", "id", "Q3"),
)
