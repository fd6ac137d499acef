"""Pictures of a gesture run (:mod:`lambdamuscle.experiments.gestures`), as a speech
scientist reads them: mm, forward to the left in lateral views (the face looks left), up is
up, the rest shape drawn behind the final one.

- ``views.png``: frontal and lateral views of the final shape, coloured by |u| (mm), with
  the rest silhouette and a 10 mm scale bar (:func:`lambdamuscle.io.render.render_views`);
- ``profile.png``: the midsagittal lip profile, rest and final, with the measuring points;
  :func:`compare_profiles` draws several runs (both laws) in one;
- ``histories.png``: the four measures against time (protrusion of both lips, aperture
  height, aperture width, and the penetration), the commands below them (lambda* or
  excitation per muscle, the jaw angle), the end of each command ramp marked on every panel;
- ``gesture.gif``: frontal and lateral views every few steps (imageio), one colour range.
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np

from lambdamuscle.io.render import SHAPE_COLOURS, plot_midsagittal_profile, render_views

__all__ = ["command_curves", "compare_profiles", "gesture_figures", "plot_histories"]

LAW_LABEL = {"dfm": "DFM", "hill": "Hill"}


def _setup(md, name: str):
    return SimpleNamespace(mesh=md, name=name,
                           upper_lip_node=int(md.node_sets["upper_lip_point"][0]),
                           lower_lip_node=int(md.node_sets["lower_lip_point"][0]))


def command_curves(model, t: np.ndarray) -> list[tuple[str, str, np.ndarray]]:
    """(label, kind, values) of each muscle's command and the jaw angle (deg) at times t;
    kind is 'lambda*', 'excitation', 'activation' or 'jaw'."""
    import math

    curves = []
    for mu in model.muscles:
        kind = "lambda*" if mu.law == "dfm" else mu.command_is
        curves.append((mu.name, kind, np.array([float(mu.signal(s)) for s in t])))
    for b in model.boundary:
        if b.type == "rigid-motion":
            ang = b.rigid["angle"]
            curves.append((f"jaw ({b.node_set})", "jaw",
                           np.array([math.degrees(ang(s)) for s in t])))
    return curves


def _ramp_ends(curves, t: np.ndarray) -> list[float]:
    """Times where a command stops changing (the end of its ramp)."""
    ends = set()
    for _, _, v in curves:
        moving = np.flatnonzero(np.abs(np.diff(v)) > 1e-12 * max(np.abs(v).max(), 1.0))
        if len(moving) and moving[-1] + 1 < len(t) - 1:  # stops before the end
            ends.add(round(float(t[moving[-1] + 1]), 6))
    return sorted(ends)


def plot_histories(rows: list[list[float]], curves, title: str, path: Path,
                   law: str = "", split: list[tuple[float, float]] | None = None,
                   tolerance: float | None = None,
                   overlaps: list[tuple[float, float]] | None = None) -> None:
    """Measures (rows of gesture.csv) and commands against time, in mm and ms. ``split``:
    per row (lip-lip, lips-teeth) penetration (m), drawn apart in panel d) instead of their
    maximum, with the contact's ``tolerance`` (m) and the 0.1 mm target marked;
    ``overlaps``: (t, the volumetric lip overlap (m)) at the animation's frames, as markers
    in panel d)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    a = np.asarray(rows, dtype=float)
    t = a[:, 0]
    tc = np.linspace(t[0], t[-1], 400) if len(t) > 1 else t
    ends = _ramp_ends([(n, k, v) for n, k, v in curves], tc)
    fig, axes = plt.subplots(3, 2, figsize=(10, 8.6), sharex=True,
                             gridspec_kw={"height_ratios": [1, 1, 0.8]})
    panels = [
        (axes[0, 0], "protrusion (mm)", [(1, "upper lip", "-"), (2, "lower lip", "--")]),
        (axes[0, 1], "aperture height (mm)", [(3, "midsagittal gap", "-")]),
        (axes[1, 0], "aperture width (mm)", [(4, "commissure to commissure", "-")]),
        (axes[1, 1], "penetration (mm)", [(5, "max penetration", "-")]),
    ]
    if split is not None and len(split) == len(a):
        a = np.column_stack([a, np.asarray(split, dtype=float)])
        panels[3] = (axes[1, 1], "penetration (mm)", [(a.shape[1] - 2, "lip-lip", "-"),
                                                      (a.shape[1] - 1, "lips-teeth", "--")])
        if tolerance is not None:
            axes[1, 1].axhline(1e3 * tolerance, color="0.5", lw=0.8, ls="-.",
                               label="lip-lip tolerance")
        axes[1, 1].axhline(0.1, color="0.3", lw=0.8, ls=":", label="0.1 mm")
    if overlaps:
        ov = np.asarray(overlaps, dtype=float).reshape(-1, 2)
        axes[1, 1].plot(1e3 * ov[:, 0], 1e3 * ov[:, 1], "o", ms=3.5, mfc="none",
                        color="0.25", label="lip overlap (volume)")
    for k, (ax, ylabel, series) in enumerate(panels):
        for j, (col, label, ls) in enumerate(series):
            ax.plot(1e3 * t, 1e3 * a[:, col], ls, color=SHAPE_COLOURS[j], lw=1.8, label=label)
        ax.set_ylabel(ylabel)
        ax.grid(color="0.9", lw=0.5)
        if k == 3:  # penetration: up to five entries, two columns above the curves
            lo, hi = ax.get_ylim()
            ax.set_ylim(lo, lo + 1.35 * (hi - lo))
            ax.legend(fontsize=7, loc="upper left", ncol=2)
        else:
            ax.legend(fontsize=8, loc="best")
        ax.set_title("abcd"[k] + ") " + ylabel.split(" (")[0], fontsize=10, loc="left")
    # commands: muscles on the left axis, the jaw angle on the right one
    for ax in axes[2]:
        ax.set_xlabel("time (ms)")
    axm, axj = axes[2, 0], axes[2, 1]
    jaw = [(n, v) for n, k, v in curves if k == "jaw"]
    musc = [(n, k, v) for n, k, v in curves if k != "jaw"]
    for j, (name, kind, v) in enumerate(musc):
        axm.plot(1e3 * tc, v, color=SHAPE_COLOURS[j % len(SHAPE_COLOURS)], lw=1.6,
                 ls=("-", "--", ":", "-.")[j % 4], label=f"{name} {kind}")
    kinds = sorted({k for _, k, _ in musc})
    axm.set_ylabel(" / ".join(kinds) if kinds else "no muscle")
    axm.set_title("e) muscle commands", fontsize=10, loc="left")
    if musc:
        axm.legend(fontsize=8, loc="best")
    for name, v in jaw:
        axj.plot(1e3 * tc, v, color="k", lw=1.6, label=f"{name}: + opens")
    if not jaw:
        axj.plot(1e3 * tc, np.zeros_like(tc), color="k", lw=1.6, label="jaw held (fixed)")
        jaw = [("held", None)]
    axj.axhline(0.0, color="0.6", lw=0.8)
    axj.set_ylabel("jaw angle (deg)")
    axj.set_title("f) jaw rotation", fontsize=10, loc="left")
    if jaw:
        axj.legend(fontsize=8, loc="best")
    for ax in axes.ravel():
        for te in ends:
            ax.axvline(1e3 * te, color="0.5", lw=0.8, ls=":")
        ax.grid(color="0.9", lw=0.5)
    if ends:
        lo, hi = axes[0, 0].get_xlim()
        right = 1e3 * ends[0] > lo + 0.6 * (hi - lo)  # near the right edge: text to the left
        axes[0, 0].annotate("end of command ramp", (1e3 * ends[0], 1.0),
                            xycoords=("data", "axes fraction"), fontsize=7, color="0.4",
                            ha="right" if right else "left", va="top",
                            xytext=(-3 if right else 3, -3), textcoords="offset points")
    fig.suptitle(title + (f" ({LAW_LABEL.get(law, law)})" if law else ""))
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def compare_profiles(md, runs: list[tuple[str, np.ndarray]], path: Path, name: str) -> None:
    """Midsagittal profile at rest and for each (label, nodal displacement at md.points)."""
    plot_midsagittal_profile(_setup(md, name), [(label, md.points, u) for label, u in runs],
                             path)


def _gif(md, frames, path: Path, title: str) -> None:
    import imageio.v2 as imageio

    setup = _setup(md, title)
    hi = max(float(1e3 * np.linalg.norm(u, axis=1).max()) for _, u in frames)
    clim = (0.0, max(hi, 1e-3))
    images = [render_views(setup, [(f"t = {1e3 * t:.0f} ms", md.points, u)], None,
                           title=title, scalar="displacement", window=(900, 400), clim=clim)
              for t, u in frames]
    imageio.mimsave(path, images, duration=0.12, loop=0)


def gesture_figures(out: Path, md, landmarks, name: str, law: str, model, rows, final_u,
                    frames, split: list[tuple[float, float]] | None = None,
                    overlaps: list[tuple[float, float]] | None = None) -> None:
    """views.png, profile.png, histories.png and gesture.gif of a run (module docstring)."""
    from lambdamuscle.experiments.gestures import GESTURES

    label = LAW_LABEL.get(law, law)
    title = f"{name} {GESTURES[name].split(':')[0]}"
    setup = _setup(md, f"{title}, {label}")
    render_views(setup, [(f"{label}, final", md.points, final_u)], out / "views.png",
                 title=f"{title}: final shape over the rest outline (black)",
                 scalar="displacement")
    compare_profiles(md, [(label, final_u)], out / "profile.png", f"{title}, {label}")
    t = np.asarray(rows, dtype=float)[:, 0]
    tc = np.linspace(t[0], t[-1], 400) if len(t) > 1 else t
    tols = [float(c.penetration_tol) for c in getattr(model.spec, "contact", [])
            if c.method == "augmented-lagrangian"]
    plot_histories(rows, command_curves(model, tc), title, out / "histories.png", law,
                   split=split, tolerance=min(tols) if tols else None, overlaps=overlaps)
    if frames:
        _gif(md, [(0.0, np.zeros_like(final_u)), *frames], out / "gesture.gif",
             f"{title}, {label}")
