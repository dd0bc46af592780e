"""Would a longer budget make the baselines' loss curves flat? Read from the committed curves alone.

    .venv/bin/python experiments/flatness_extrapolation/flatness_extrapolation.py [--reports results/baselines]
                                                                               [--out experiments/flatness_extrapolation/flatness.md]

Issue 6 asks for a training-loss curve "flat over the last 20 % of training" within ≤ 90 min of
this machine's CPU. For every committed report (results/baselines/<method>/<task>_report.json) this
prints the flatness ratio (:func:`bench.reports.flatness`: mean loss over the second half of the
last 20 % of the steps / over the first half) of the curve cut at 25 … 100 % of its steps: had
training stopped there, that is the ratio its report would show. ACT trains at a constant learning
rate (as the official code, imitate_episodes.py), so its prefixes are the curves of shorter budgets;
DP3's cosine schedule decays to zero at the last step, so its prefixes stop at a learning rate its
full run never saw there (shown, not extrapolated). For ACT it also fits L(t) = L∞ + c·t^(−a)
(L∞, c, a ≥ 0) to the curve from 10 % of its steps on and gives the steps (and minutes at the
report's measured s/step) at which the fitted curve's ratio would reach 0.95 and 0.98, or "never"
when L∞ = 0 (a pure power law has the same ratio at every budget). How far to trust that: the same
fit on the first 75 % of the curve, asked for the ratio of the whole run, against the ratio
measured. Nothing is trained or simulated: a second's work.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from bench.reports import flatness

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]

FRACTIONS = (0.25, 0.5, 0.75, 1.0)
TARGETS = (0.95, 0.98)


def prefix_ratio(curve: list[list[float]], frac: float) -> float:
    """The flatness ratio of the curve cut at ``frac`` of its last step."""
    end = curve[-1][0] * frac
    return flatness([p for p in curve if p[0] <= end])["ratio"]


def fit_power_law(curve: list[list[float]], start_frac: float = 0.1) -> tuple[float, float, float]:
    """Least-squares (L∞, c, a) of L(t) = L∞ + c·t^(−a) over the points from ``start_frac`` of the steps on."""
    from scipy.optimize import curve_fit

    t = np.array([s for s, _ in curve], float)
    y = np.array([v for _, v in curve], float)
    keep = t >= t[-1] * start_frac
    t, y = t[keep], y[keep]
    t0 = t[-1]

    def f(x: np.ndarray, l_inf: float, c: float, a: float) -> np.ndarray:
        return l_inf + c * (x / t0) ** (-a)

    # unbounded, the fit on part of a curve wanders to L∞ < 0 and predicts ratios > 1
    (l_inf, c, a), _ = curve_fit(f, t, y, p0=(y.min() * 0.5, y.min() * 0.5, 0.5),
                                 bounds=([0.0, 0.0, 0.0], [np.inf, np.inf, 5.0]), maxfev=20000)
    return float(l_inf), float(c) * t0 ** float(a), float(a)  # c in units of t^a


def model_ratio(l_inf: float, c: float, a: float, steps: float) -> float:
    """The flatness ratio of the fitted curve trained for ``steps`` (halves of its last 20 %)."""
    grid = np.linspace(0.8 * steps, steps, 401)
    y = l_inf + c * grid ** (-a)
    return float(y[200:].mean() / y[:200].mean())


def steps_to_ratio(l_inf: float, c: float, a: float, target: float, start: float) -> float | None:
    """The smallest budget ≥ ``start`` (doubling, then bisection) whose fitted ratio reaches ``target``;
    None when L∞ = 0 (the ratio of a pure power law does not depend on the budget)."""
    if l_inf <= 0:
        return None
    if model_ratio(l_inf, c, a, start) >= target:
        return start
    lo, hi = start, start
    while model_ratio(l_inf, c, a, hi) < target:
        lo, hi = hi, hi * 2
        if hi > start * 2 ** 20:
            return None
    for _ in range(40):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if model_ratio(l_inf, c, a, mid) < target else (lo, mid)
    return hi


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reports", default=str(REPO / "results" / "baselines"), help="where the `bench report train` reports are")
    ap.add_argument("--out", default=str(HERE / "flatness.md"))
    args = ap.parse_args(argv)
    rows = []
    for path in sorted(Path(args.reports).glob("*/*_report.json")):
        rep = json.loads(path.read_text())
        curve, ck = rep["curve"], rep["checkpoint"]
        s_per_step = ck["train_s"] / ck["steps"]
        ratios = " | ".join(f"{prefix_ratio(curve, fr):.3f}" for fr in FRACTIONS)
        fit, need = "— (cosine schedule)", "— | —"
        if rep["method"] == "act":
            l_inf, c, a = fit_power_law(curve)
            head_part = [p for p in curve if p[0] <= curve[-1][0] * 0.75]
            check = model_ratio(*fit_power_law(head_part), float(curve[-1][0]))
            fit = f"L∞ {l_inf:.4f}, a {a:.2f}; from 75 %: {check:.3f}"
            cells = []
            for target in TARGETS:
                n = steps_to_ratio(l_inf, c, a, target, float(ck["steps"]))
                cells.append("never" if n is None else f"{n:,.0f} steps ≈ {n * s_per_step / 60:,.0f} min")
            need = " | ".join(cells)
        rows.append(f"| {rep['method']} | {path.name[:-len('_report.json')]} | {ck['steps']} | "
                    f"{ck['train_s'] / 60:.0f} | {ratios} | {fit} | {need} |")
    head = ("| method | report | steps | train min | " + " | ".join(f"ratio at {int(f * 100)} %" for f in FRACTIONS)
            + " | fit (ACT); its ratio at 100 % from the first 75 % | " + " | ".join(f"budget for ratio ≥ {t}" for t in TARGETS) + " |")
    text = "\n".join([
        "# Loss-curve flatness against the training budget (issue 6)",
        "",
        "Generated by `python experiments/flatness_extrapolation/flatness_extrapolation.py` from the committed reports "
        "(results/baselines/<method>/<report>.json; each names the revision that trained it). Ratio = mean "
        "training loss over the second half of the last 20 % of the steps / over the first half, of the curve "
        "cut at that fraction of its steps (1.0 = the report's own). Budgets: the fitted ACT curve's "
        "(constant learning rate) steps to reach the ratio, in minutes at the report's own s/step; an "
        "extrapolation, as good as the 75 % fit's prediction of the measured ratio at 100 %.",
        "",
        head,
        "|" + "---|" * (head.count("|") - 1),
        *rows,
        "",
    ])
    Path(args.out).write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
