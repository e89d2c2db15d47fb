"""Figures of the paper (Figs. 5-11) regenerated from saved results, and the formation animation.

Every function takes :class:`~cftlab.results.Result` objects and returns the matplotlib ``Figure`` so
that users can restyle it; :func:`save_figures` writes PNG and PDF. Robots are coloured by cluster (one
colour per cluster, line styles within a cluster), axes carry the paper's symbols and SI units.
Matplotlib is imported lazily (never on the simulation path).
"""

from __future__ import annotations

import shutil
from collections.abc import Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["FIGURES", "animate", "fig5", "fig6", "fig7", "fig8", "fig9", "fig10", "fig11", "save_figures",
           "style"]

_LS = ["-", "--", ":", "-."]


def style():
    """Context manager applying the packaged ``cftlab.mplstyle``."""
    import matplotlib.pyplot as plt

    return plt.style.context(str(resources.files("cftlab") / "cftlab.mplstyle"))


def _plt():
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg", "pdf", "svg") and not _has_display():
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _has_display() -> bool:
    import os

    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _colors(res) -> tuple[list[Any], list[str]]:
    import matplotlib

    cmap = matplotlib.colormaps["tab10"]
    cl = res.ds["cluster"].values
    uniq = list(dict.fromkeys(cl.tolist()))
    cols, styles, seen = [], [], {c: 0 for c in uniq}
    for c in cl:
        cols.append(cmap(uniq.index(c) % 10))
        styles.append(_LS[seen[c] % len(_LS)])
        seen[c] += 1
    return cols, styles


def _per_robot(ax, res, var: str, axis: int, ylabel: str, title: str, legend: bool = False) -> None:
    ds = res.ds
    t = ds["time"].values
    cols, styles = _colors(res)
    for i, rb in enumerate(ds["robot"].values):
        ax.plot(t, ds[var].values[:, i, axis], color=cols[i], ls=styles[i], label=f"robot {rb}")
    ax.set_xlabel("time $t$ (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    if legend:
        ax.legend(ncol=2)


def _per_axis_figure(res, var: str, ylabel: str, title: str):
    """One panel per joint axis of ``var`` for every robot; ``ylabel`` is formatted with ``a`` (1-based)."""
    plt = _plt()
    with style():
        fig, axes = plt.subplots(1, 2, figsize=(9, 3.6), constrained_layout=True)
        for a, ax in enumerate(axes):
            _per_robot(ax, res, var, a, ylabel.format(a=a + 1), f"({'ab'[a]}) axis {a + 1}", legend=a == 1)
        fig.suptitle(title)
    return fig


def fig5(res, times: Sequence[float] | None = None):
    """Fig. 5: paths of all robots (q_i1, q_i2) and of the leaders + r, with the formations at several times."""
    plt = _plt()
    ds = res.ds
    t = ds["time"].values
    if times is None:  # the initial positions are scattered: formations are drawn from t_end/4 on
        times = [float(x) for x in np.linspace(t[-1] / 4, t[-1], 4)]
    cols, styles = _colors(res)
    cl = ds["cluster"].values
    with style():
        fig, ax = plt.subplots(figsize=(6.6, 6.2), constrained_layout=True)
        q = ds["q"].values
        for i, rb in enumerate(ds["robot"].values):
            ax.plot(q[:, i, 0], q[:, i, 1], color=cols[i], ls=styles[i], lw=0.9, label=f"robot {rb}")
            ax.plot(q[0, i, 0], q[0, i, 1], "o", color=cols[i], ms=3)
        x0 = ds["x0"].values
        for k, _ld in enumerate(ds["leader"].values):
            ax.plot(x0[:, k, 0], x0[:, k, 1], color="k", lw=0.8, ls=(0, (4, 2)),
                    label="virtual leaders $x_{0,k}$" if k == 0 else None)
        for tt in times:
            j = int(np.argmin(np.abs(t - tt)))
            for c in np.unique(cl):
                idx = np.flatnonzero(cl == c)
                pts = q[j, idx]
                ctr = pts.mean(0)
                order = np.argsort(np.arctan2(pts[:, 1] - ctr[1], pts[:, 0] - ctr[0]))
                poly = np.vstack([pts[order], pts[order][:1]])
                ax.plot(poly[:, 0], poly[:, 1], color=cols[idx[0]], lw=1.4, alpha=0.9)
                ax.plot(x0[j, list(ds["leader"].values).index(c), 0], x0[j, list(ds["leader"].values).index(c), 1],
                        "k*", ms=6)
            ax.annotate(f"t = {t[j]:.1f} s", q[j, 0], fontsize=7, xytext=(4, 4), textcoords="offset points")
        ax.set_xlabel("$q_{i,1}$ / X (rad)")
        ax.set_ylabel("$q_{i,2}$ / Y (rad)")
        ax.set_title("Fig. 5: cluster formation tracking on the XY plane\n(dots: initial positions; "
                     "formations and leaders (*) at t = " + ", ".join(f"{x:.1f}" for x in times) + " s)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(ncol=2, loc="upper right", fontsize=6.5)
    return fig


def fig6(res):
    """Fig. 6: (a, b) tracking errors e_i per axis, (c, d) observer errors x~_i, (e, f) local errors e^_i."""
    plt = _plt()
    with style():
        fig, axes = plt.subplots(3, 2, figsize=(9, 8), sharex=True, constrained_layout=True)
        for a in range(2):
            _per_robot(axes[0, a], res, "e", a, f"$e_{{i,{a + 1}}}$ (rad)", f"({'ab'[a]}) tracking error, axis {a + 1}",
                       legend=a == 1)
            _per_robot(axes[1, a], res, "xtilde", a, f"$\\tilde x_{{i,{a + 1}}}$ (rad)",
                       f"({'cd'[a]}) observer error, axis {a + 1}")
            _per_robot(axes[2, a], res, "e_hat", a, f"$\\hat e_{{i,{a + 1}}}$ (rad)",
                       f"({'ef'[a]}) local error, axis {a + 1}")
        fig.suptitle("Fig. 6: tracking, observer and local errors")
    return fig


def fig7(res, band: float = 0.1):
    """Fig. 7: e_i zoomed on the ±band, with the time of entry marked."""
    from .metrics import tracking_time

    t_in = tracking_time(res.ds, band)
    fig = _per_axis_figure(res, "e", "$e_{{i,{a}}}$ (rad)", f"Fig. 7: tracking errors within ±{band:g}")
    with style():
        for ax in fig.get_axes():
            ax.axhspan(-band, band, color="0.85", zorder=0)
            ax.set_ylim(-3 * band, 3 * band)
            if t_in is not None:
                ax.axvline(t_in, color="k", ls="--", lw=0.9)
                ax.annotate(f"all $|e_i|<{band:g}$ from t = {t_in:.2f} s", (t_in, 2.4 * band), fontsize=7,
                            xytext=(4, 0), textcoords="offset points")
    return fig


def fig8(res):
    """Fig. 8: velocity tracking errors ė_i = q̇_i − v_{0,k}."""
    return _per_axis_figure(res, "ed", "$\\dot e_{{i,{a}}}$ (rad/s)", "Fig. 8: velocity tracking errors")


def fig9(res):
    """Fig. 9: ‖K̂_i‖_F and ϖ̂_i (neural adaptive parameters)."""
    plt = _plt()
    ds = res.ds
    t = ds["time"].values
    cols, styles = _colors(res)
    kn = np.sqrt((ds["Khat"].values ** 2).sum(axis=(2, 3)))
    with style():
        fig, axes = plt.subplots(1, 2, figsize=(9, 3.6), constrained_layout=True)
        for i, rb in enumerate(ds["robot"].values):
            axes[0].plot(t, kn[:, i], color=cols[i], ls=styles[i], label=f"robot {rb}")
            axes[1].plot(t, ds["varpi"].values[:, i], color=cols[i], ls=styles[i])
        axes[0].set_ylabel("$\\|\\hat K_i\\|_F$ (N m)")
        axes[1].set_ylabel("$\\hat\\varpi_i$ (N m)")
        axes[0].set_title("(a) RBF weights")
        axes[1].set_title("(b) adaptive bound")
        for ax in axes:
            ax.set_xlabel("time $t$ (s)")
        axes[0].legend(ncol=2)
        fig.suptitle("Fig. 9: neural adaptive parameters")
    return fig


def fig10(res):
    """Fig. 10: NN approximation error ε_i = F_i − K̂_iᵀφ_i."""
    return _per_axis_figure(res, "eps", "$\\varepsilon_{{i,{a}}}$ (N m)",
                            "Fig. 10: RBF approximation error of the lumped uncertainty")


def fig11(res_comp, res_nocomp, robot: int = 0):
    """Fig. 11: τ of one robot (a) without and (b) with deadzone compensation."""
    plt = _plt()
    with style():
        fig, axes = plt.subplots(1, 2, figsize=(9, 3.6), sharey=True, constrained_layout=True)
        for ax, res, title in ((axes[0], res_nocomp, "(a) without compensation (ft-no-compensation)"),
                               (axes[1], res_comp, "(b) with compensation (HFNA)")):
            ds = res.ds
            t = ds["time"].values
            rb = ds["robot"].values[robot]
            for a, c in enumerate(("C0", "C3")):
                ax.plot(t, ds["tau"].values[:, robot, a], color=c, label=f"$\\tau_{{{rb},{a + 1}}}$")
            ax.set_xlabel("time $t$ (s)")
            ax.set_title(title)
            ax.legend()
        axes[0].set_ylabel(f"control torque of robot {res_comp.ds['robot'].values[robot]} (N m)")
        fig.suptitle("Fig. 11: control input with and without deadzone compensation")
    return fig


FIGURES = {"fig5": fig5, "fig6": fig6, "fig7": fig7, "fig8": fig8, "fig9": fig9, "fig10": fig10}


def save_figures(res, out: str | Path, baseline=None, formats: Sequence[str] = ("png", "pdf")) -> list[Path]:
    """Write Figs. 5-10 (and Fig. 11 when the ``ft-no-compensation`` run is given) as PNG and PDF."""
    plt = _plt()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    figs = {name: f(res) for name, f in FIGURES.items()}
    if baseline is not None:
        figs["fig11"] = fig11(res, baseline)
    for name, fig in figs.items():
        for fmt in formats:
            p = out / f"{name}.{fmt}"
            fig.savefig(p)
            written.append(p)
        plt.close(fig)
    return written


def animate(res, out: str | Path, fps: int = 20, frames: int = 150, mp4: bool = True) -> list[Path]:
    """GIF (and MP4 where ffmpeg exists) of the formations moving, with the leaders and formation outlines."""
    plt = _plt()
    from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter

    ds = res.ds
    t = ds["time"].values
    q, x0 = ds["q"].values, ds["x0"].values
    cl = ds["cluster"].values
    leaders = list(ds["leader"].values)
    cols, _ = _colors(res)
    idx_frames = np.unique(np.linspace(0, len(t) - 1, min(frames, len(t))).astype(int))
    with style():
        fig, ax = plt.subplots(figsize=(5.5, 5.2), constrained_layout=True)
        lo = np.minimum(q.reshape(-1, 2).min(0), x0.reshape(-1, 2).min(0)) - 0.3
        hi = np.maximum(q.reshape(-1, 2).max(0), x0.reshape(-1, 2).max(0)) + 0.3
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("$q_{i,1}$ / X (rad)")
        ax.set_ylabel("$q_{i,2}$ / Y (rad)")
        for k in range(len(leaders)):
            ax.plot(x0[:, k, 0], x0[:, k, 1], color="0.6", lw=0.7, ls="--")
        dots = ax.scatter(q[0, :, 0], q[0, :, 1], c=cols, s=22, zorder=3)
        lead = ax.scatter(x0[0, :, 0], x0[0, :, 1], marker="*", c="k", s=60, zorder=3, label="leaders")
        outlines = {c: ax.plot([], [], color=cols[int(np.flatnonzero(cl == c)[0])], lw=1.3)[0] for c in np.unique(cl)}
        trails = [ax.plot([], [], color=cols[i], lw=0.6, alpha=0.6)[0] for i in range(q.shape[1])]
        title = ax.set_title("")
        ax.legend(loc="upper right")

        def update(fi: int):
            j = idx_frames[fi]
            dots.set_offsets(q[j])
            lead.set_offsets(x0[j])
            for c, line in outlines.items():
                pts = q[j, cl == c]
                ctr = pts.mean(0)
                order = np.argsort(np.arctan2(pts[:, 1] - ctr[1], pts[:, 0] - ctr[0]))
                poly = np.vstack([pts[order], pts[order][:1]])
                line.set_data(poly[:, 0], poly[:, 1])
            j0 = max(0, j - 100)
            for i, tr in enumerate(trails):
                tr.set_data(q[j0:j + 1, i, 0], q[j0:j + 1, i, 1])
            title.set_text(f"cluster formations, t = {t[j]:.2f} s")
            return [dots, lead, title, *outlines.values(), *trails]

        anim = FuncAnimation(fig, update, frames=len(idx_frames), blit=False)
        out = Path(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        gif = out.with_suffix(".gif")
        anim.save(gif, writer=PillowWriter(fps=fps))
        written = [gif]
        if mp4 and shutil.which("ffmpeg"):
            mp = out.with_suffix(".mp4")
            anim.save(mp, writer=FFMpegWriter(fps=fps))
            written.append(mp)
        plt.close(fig)
    return written
