"""The paper's first two figures (quasi-static, single element, uniaxial along the fibres).

Figure 1: DFM fibre stress-stretch curves for several lambda*, without (DFM alone, a
negligible matrix that only keeps the element stable) and with the passive surrounding tissue
(the face tissue law of the Badin model, Mooney-Rivlin c10 = 2500 Pa, c20 = 1175 Pa). The raw
DFM law is shown (cap = none). The horizontal shift that the tissue causes is measured at a
reference stress on the rising part of each curve: delta = lam(with tissue) - lam(alone).

Figure 2: Hill active curves at several activation levels and DFM curves at several lambda*
with the maximum-voluntary cap, both on the negligible matrix. For each DFM curve the
activation whose Hill curve is closest (least squares) is found and the differences below and
above rest length are reported.

Stretches: ``points`` equally spaced from ``stretch_min`` to ``stretch_max`` plus the kinks of
the curves (each lambda*, where the DFM's [lam - lambda*]^+ switches on), so that the piecewise
curves are drawn with their corners where they are. CSV and JSON in SI units (stress in Pa,
the unit in the column name: ``P11_Pa``); the plots in kPa. Colours: the Okabe-Ito palette
(colour-blind safe) and greys.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lambdamuscle.experiments.material_test import run_material_test
from lambdamuscle.io.csv_table import CsvTable, clean_json
from lambdamuscle.materials.isotropic import MooneyRivlin, NeoHookean
from lambdamuscle.muscle import laws
from lambdamuscle.muscle.params import C_LITERATURE, DFMParams, HillParams


@dataclass
class FigureSettings:
    sigma_max: float = 1.0e5          # Pa (ArtiSynth's orbicularis oris)
    l0: float = 0.03                  # m: rest fibre length, k = c l0
    c: float = C_LITERATURE           # 1/m
    stretch_min: float = 0.6
    stretch_max: float = 1.4
    points: int = 81
    lambda_stars: tuple[float, ...] = (0.7, 0.8, 0.9, 1.0, 1.1, 1.2)
    activations: tuple[float, ...] = (0.25, 0.5, 0.75, 1.0)
    kappa: float = 1.0e9
    tissue: dict = field(default_factory=lambda: {"c10": 2500.0, "c20": 1175.0})

    @property
    def stretches(self) -> np.ndarray:
        """The sampled stretches: equally spaced, with the kinks (each lambda*) added."""
        grid = np.linspace(self.stretch_min, self.stretch_max, self.points)
        kinks = [ls for ls in self.lambda_stars if self.stretch_min < ls < self.stretch_max]
        both = np.concatenate([grid, kinks])
        both = np.sort(both)
        keep = np.concatenate([[True], np.diff(both) > 1e-9 * (self.stretch_max
                                                               - self.stretch_min)])
        return both[keep]

    def negligible_matrix(self) -> NeoHookean:
        return NeoHookean(mu=1e-4 * self.sigma_max, kappa=self.kappa)

    def tissue_law(self) -> MooneyRivlin:
        return MooneyRivlin(kappa=self.kappa, **self.tissue)


def _curve(material, law, stretches) -> np.ndarray:
    rows = run_material_test(material, "uniaxial", stretches, active=law)
    return np.array([r.P[0, 0] for r in rows])


def _crossing(stretches, stress, level) -> float:
    """First stretch at which the (rising) curve reaches ``level`` (linear interpolation)."""
    above = np.flatnonzero(stress >= level)
    if len(above) == 0 or above[0] == 0:
        return float("nan")
    j = above[0]
    s0, s1 = stress[j - 1], stress[j]
    return float(stretches[j - 1] + (level - s0) / (s1 - s0) * (stretches[j] - stretches[j - 1]))


def figure1(settings: FigureSettings, out: Path, progress=None) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    lam = settings.stretches
    k = settings.c * settings.l0
    table = CsvTable(out / "fig1.csv", ["model", "lambda_star", "stretch", "P11_Pa"])
    curves: dict[tuple[str, float], np.ndarray] = {}
    for ls in settings.lambda_stars:
        law = DFMParams(sigma_max=settings.sigma_max, lambda_star=ls, k=k, cap="none")
        for model, material in (("dfm", settings.negligible_matrix()),
                                ("dfm+passive", settings.tissue_law())):
            stress = _curve(material, law, lam)
            curves[(model, ls)] = stress
            for x, s in zip(lam, stress, strict=True):
                table.append([model, ls, float(x), float(s)], flush=False)
            if progress:
                progress(f"fig1 {model} lambda*={ls}")
    table.flush()
    # shift at a reference stress on the rising part of each curve
    level = 0.05 * settings.sigma_max
    shifts = []
    for ls in settings.lambda_stars:
        a = _crossing(lam, curves[("dfm", ls)], level)
        b = _crossing(lam, curves[("dfm+passive", ls)], level)
        shifts.append({"lambda_star": ls, "stretch_dfm": a, "stretch_dfm_passive": b,
                       "shift": b - a})
    # passive contribution itself (what moves the curves)
    passive = _curve(settings.tissue_law(), None, lam)
    summary = {
        "reference_stress_Pa": level,
        "k": k,
        "shifts": shifts,
        "passive_P11_at_stretch_0.8_Pa": float(np.interp(0.8, lam, passive)),
        "passive_P11_at_stretch_1.2_Pa": float(np.interp(1.2, lam, passive)),
        "statement": _shift_statement(shifts),
    }
    (out / "fig1_summary.json").write_text(json.dumps(clean_json(summary), indent=2))
    _plot_fig1(lam, curves, shifts, level, settings, out / "fig1.png")
    return summary


def _shift_statement(shifts) -> str:
    below = [s for s in shifts if np.isfinite(s["shift"]) and s["stretch_dfm"] < 1.0]
    above = [s for s in shifts if np.isfinite(s["shift"]) and s["stretch_dfm"] > 1.0]
    parts = []
    if below:
        parts.append("for stretch < 1 the tissue shifts the curves by "
                     + ", ".join(f"{s['shift']:+.4f}" for s in below)
                     + (" (to the right)" if all(s["shift"] > 0 for s in below) else ""))
    if above:
        parts.append("for stretch > 1 by "
                     + ", ".join(f"{s['shift']:+.4f}" for s in above)
                     + (" (to the left)" if all(s["shift"] < 0 for s in above) else ""))
    return "; ".join(parts)


def figure2(settings: FigureSettings, out: Path, progress=None) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    lam = settings.stretches
    k = settings.c * settings.l0
    matrix = settings.negligible_matrix()
    table = CsvTable(out / "fig2.csv", ["model", "level", "stretch", "P11_Pa"])
    hill_curves, dfm_curves = {}, {}
    for a in settings.activations:
        stress = _curve(matrix, HillParams(sigma_max=settings.sigma_max, activation=a), lam)
        hill_curves[a] = stress
        for x, s in zip(lam, stress, strict=True):
            table.append(["hill", a, float(x), float(s)], flush=False)
        if progress:
            progress(f"fig2 hill a={a}")
    for ls in settings.lambda_stars:
        stress = _curve(matrix, DFMParams(sigma_max=settings.sigma_max, lambda_star=ls, k=k,
                                          cap="hill"), lam)
        dfm_curves[ls] = stress
        for x, s in zip(lam, stress, strict=True):
            table.append(["dfm", ls, float(x), float(s)], flush=False)
        if progress:
            progress(f"fig2 dfm lambda*={ls}")
    table.flush()
    # Hill at activation a is a * (Hill at a = 1) up to the negligible matrix: best a by
    # least squares, then the differences below and above rest length
    passive = _curve(matrix, None, lam)
    h1 = hill_curves[max(settings.activations)] - passive
    h1 = h1 / max(settings.activations)
    comparisons = []
    below, above = lam < 1.0, lam > 1.0
    for ls, stress in dfm_curves.items():
        d = stress - passive
        a_best = float(np.clip(np.dot(d, h1) / np.dot(h1, h1), 0.0, 1.0))
        diff = d - a_best * h1
        comparisons.append({
            "lambda_star": ls,
            "best_activation": a_best,
            "max_abs_diff_below_rest_Pa": float(np.abs(diff[below]).max()),
            "max_abs_diff_above_rest_Pa": float(np.abs(diff[above]).max()),
            "dfm_slope_above_rest": float(np.polyfit(lam[above], d[above], 1)[0]),
            "hill_slope_above_rest": float(np.polyfit(lam[above], a_best * h1[above], 1)[0]),
        })
    mvc = laws.mvc_stress(lam, settings.sigma_max)
    summary = {"k": k, "comparisons": comparisons,
               "max_dfm_over_mvc": float(max(((dfm_curves[ls] - passive) / np.maximum(mvc, 1e-9))
                                             [mvc > 1e-3 * settings.sigma_max].max()
                                             for ls in dfm_curves))}
    (out / "fig2_summary.json").write_text(json.dumps(clean_json(summary), indent=2))
    _plot_fig2(lam, hill_curves, dfm_curves, mvc, out / "fig2.png")
    return summary


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


#: Okabe-Ito palette without black and yellow (too light on white)
OKABE_ITO = ("#0072B2", "#E69F00", "#009E73", "#D55E00", "#CC79A7", "#56B4E9")


def _plot_fig1(lam, curves, shifts, level, settings, path):
    plt = _plt()
    fig, (ax, axs) = plt.subplots(1, 2, figsize=(11, 4.6),
                                  gridspec_kw={"width_ratios": [1.5, 1]})
    for i, ls in enumerate(settings.lambda_stars):
        col = OKABE_ITO[i % len(OKABE_ITO)]
        ax.plot(lam, curves[("dfm", ls)] / 1e3, "-", color=col, label=f"λ* = {ls:g}")
        ax.plot(lam, curves[("dfm+passive", ls)] / 1e3, "--", color=col)
    ax.plot([], [], "k-", label="DFM alone")
    ax.plot([], [], "k--", label="DFM + passive tissue")
    ax.axhline(0, color="0.7", lw=0.6)
    ax.axhline(level / 1e3, color="0.5", lw=0.6, ls=":")
    ax.axvline(1, color="0.7", lw=0.6)
    ax.set_ylim(-0.5 * settings.sigma_max / 1e3, 4 * settings.sigma_max / 1e3)
    ax.set_xlabel("fibre stretch λ")
    ax.set_ylabel("fibre stress P11 (kPa)")
    ax.set_title("DFM stress-stretch, single element, quasi-static", fontsize=10)
    ax.legend(fontsize=8, ncol=2, loc="upper left")
    # the shift the tissue causes, at the reference stress
    ls = np.array([s["lambda_star"] for s in shifts])
    d = np.array([s["shift"] for s in shifts])
    ok = np.isfinite(d)
    axs.axhline(0, color="0.6", lw=0.8)
    axs.axvline(1, color="0.7", lw=0.6)
    axs.plot(ls[ok], d[ok], "-", color="0.4", lw=1)
    for i in np.flatnonzero(ok):
        axs.plot(ls[i], d[i], "o", color=OKABE_ITO[i % len(OKABE_ITO)], ms=7)
    axs.set_xlabel("threshold λ*")
    axs.set_ylabel("shift of the curve Δλ (with tissue − alone)")
    axs.set_title(f"threshold shift by the tissue (at P11 = {level / 1e3:g} kPa)", fontsize=10)
    axs.text(0.03, 0.95, "> 0: later onset (to the right)", transform=axs.transAxes,
             fontsize=8, va="top", color="0.3")
    axs.text(0.97, 0.05, "< 0: earlier onset (to the left)", transform=axs.transAxes,
             fontsize=8, ha="right", color="0.3")
    span = max(float(np.abs(d[ok]).max()) if ok.any() else 0.0, 1e-4)
    axs.set_ylim(-1.3 * span, 1.3 * span)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def _plot_fig2(lam, hill, dfm, mvc, path):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    greys = np.linspace(0.7, 0.0, len(hill))
    for (a, s), g in zip(hill.items(), greys, strict=True):
        ax.plot(lam, s / 1e3, "-", color=str(g), lw=1.6, label=f"Hill a = {a:g}")
    for i, (ls, s) in enumerate(dfm.items()):
        ax.plot(lam, s / 1e3, "--", color=OKABE_ITO[i % len(OKABE_ITO)], lw=1.6,
                label=f"DFM λ* = {ls:g}")
    ax.plot(lam, mvc / 1e3, ":", color="black", lw=1.4, label="max voluntary (cap)")
    ax.axvline(1, color="0.7", lw=0.6)
    ax.set_xlabel("fibre stretch λ")
    ax.set_ylabel("fibre stress P11 (kPa)")
    ax.set_title("Hill vs DFM (capped), quasi-static voluntary action", fontsize=10)
    ax.legend(fontsize=7.5, ncol=2, loc="upper left")
    ax.set_ylim(top=1.35 * float(mvc.max()) / 1e3)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
