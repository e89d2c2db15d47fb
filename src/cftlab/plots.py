"""Figures of the paper (Figs. 5-11) regenerated from saved results, and the formation animation.

Any number of joints d >= 1: per-joint figures get one panel per joint, wrapping into rows of at most
:data:`MAX_COLS` panels. The XY views of Fig. 5 and of the animation exist for the paper's d = 2 arm only;
for other d they fall back to joint trajectories / per-joint errors over time (see :func:`fig5`,
:func:`animate`).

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

__all__ = ["FIGURES", "MAX_COLS", "animate", "fig5", "fig6", "fig7", "fig8", "fig9", "fig10", "fig11", "khat_norm",
           "save_figures", "style"]

_LS = ["-", "--", ":", "-."]


def style():
    """Context manager applying the packaged ``cftlab.mplstyle``."""
    import matplotlib.pyplot as plt

    return plt.style.context(str(resources.files("cftlab") / "cftlab.mplstyle"))


def khat_norm(ds: Any) -> np.ndarray:
    """``||K_hat_i||_F`` over time, shape (time, robot): recorded as ``Khat_norm``, or from ``Khat``; zeros when
    the controller has no network."""
    if "Khat_norm" in ds:
        return np.asarray(ds["Khat_norm"].values, float)
    if "Khat" in ds:
        return np.sqrt((np.asarray(ds["Khat"].values, float) ** 2).sum(axis=(2, 3)))
    return np.zeros((ds.sizes["time"], ds.sizes["robot"]))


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


def _controller_kind(ds: Any) -> str:
    """The controller kind of a result (``controller`` attribute, else the scenario's ``controller.kind``)."""
    kind = ds.attrs.get("controller")
    if kind:
        return str(kind)
    try:
        import tomllib

        return str(tomllib.loads(ds.attrs["scenario_toml"])["controller"]["kind"])
    except (KeyError, TypeError, ValueError):
        return "unknown"


def _dof(res) -> int:
    return int(res.ds.sizes["axis"])


def _letters(k: int) -> str:
    """Panel letter of the k-th panel (0-based): a..z, aa, ab, ..."""
    s, k = "", k + 1
    while k:
        k, r = divmod(k - 1, 26)
        s = chr(97 + r) + s
    return s


def _joints(d: int) -> str:
    return f"{d} joint{'s' if d != 1 else ''}"


def _jname(res, a: int) -> str:
    """Title word of joint a (0-based): ``axis`` for the paper's two-link arm (its X/Y plane), else ``joint``."""
    return f"{'axis' if _dof(res) == 2 else 'joint'} {_jlabel(res, a)}"


def _jlabel(res, a: int) -> str:
    return str(res.ds["axis"].values[a])


def joint_units(res) -> list[str]:
    """Position unit of each joint of a result: ``rad`` for a revolute joint, ``m`` for a prismatic one (the
    result attribute ``joint_units``; results written before it existed are revolute throughout)."""
    import json

    d = _dof(res)
    raw = res.ds.attrs.get("joint_units")
    units = json.loads(raw) if isinstance(raw, str) else None
    return list(units) if isinstance(units, list) and len(units) == d else ["rad"] * d


def _common_unit(res) -> str:
    """The position unit of all joints (``rad, m`` when revolute and prismatic joints are mixed)."""
    return ", ".join(dict.fromkeys(joint_units(res)))


def _units(res, a: int) -> dict[str, str]:
    """Format fields of joint a's labels: ``u`` position (rad / m), ``v`` velocity, ``f`` generalised force."""
    u = joint_units(res)[a]
    return {"u": u, "v": f"{u}/s", "f": "N" if u == "m" else "N m"}


MAX_COLS = 4
"""Per-joint panels wrap into rows of at most this many columns."""


def _layout(d: int) -> tuple[int, int]:
    """(rows, columns) of the per-joint panels of a d-joint robot."""
    ncols = max(1, min(d, MAX_COLS))
    return -(-d // ncols), ncols


def _joint_axes(d: int, groups: int = 1, row_h: float = 3.6, sharex: bool = True):
    """Figure with ``groups`` blocks of per-joint panels (one panel per joint, at most :data:`MAX_COLS` per
    row); returns ``(fig, axes)`` with ``axes[g][a]`` the panel of joint ``a`` in block ``g``. Unused cells
    of a wrapped grid stay empty; inner x tick labels are hidden where a panel sits directly below."""
    plt = _plt()
    nrows, ncols = _layout(d)
    col_w = {1: 5.6, 2: 4.5}.get(ncols, 3.8)
    fig = plt.figure(figsize=(col_w * ncols, row_h * nrows * groups), constrained_layout=True)
    gs = fig.add_gridspec(nrows * groups, ncols)
    axes: list[list[Any]] = []
    first = None
    for g in range(groups):
        row = []
        for a in range(d):
            ax = fig.add_subplot(gs[g * nrows + a // ncols, a % ncols], sharex=first if sharex else None)
            if first is None:
                first = ax
            below = a + ncols < d or g < groups - 1
            if sharex and below:
                ax.tick_params(labelbottom=False)
            row.append(ax)
        axes.append(row)
    return fig, axes


def _legend_panel(d: int) -> int:
    """Index of the panel carrying the robot legend: the last one of the first row."""
    return _layout(d)[1] - 1


def mark_events(ax, res, labels: bool = True) -> None:
    """Vertical lines at the start (solid) and end (dotted) of every event of the run, numbered as in the
    scenario's ``[[events]]`` list (from graph.index_base); nothing for a run without events."""
    ds = res.ds
    if "event_starts" not in ds.attrs:
        return
    base = int(ds.attrs.get("index_base", 0))
    sc = res.scenario
    for k, e in enumerate(sc.events):
        a, b = e.span(sc.simulation.t_end)
        ax.axvline(a, color="0.35", lw=0.7, ls="-", zorder=0)
        if np.isfinite(b) and b < sc.simulation.t_end:
            ax.axvline(b, color="0.35", lw=0.7, ls=":", zorder=0)
        if labels:
            ax.annotate(f"E{k + base}", (a, 1.0), xycoords=("data", "axes fraction"), xytext=(2, -10),
                        textcoords="offset points", fontsize=7, color="0.25")


def _per_robot(ax, res, var: str, axis: int, ylabel: str, title: str, legend: bool = False) -> None:
    ds = res.ds
    t = ds["time"].values
    cols, styles = _colors(res)
    for i, rb in enumerate(ds["robot"].values):
        ax.plot(t, ds[var].values[:, i, axis], color=cols[i], ls=styles[i], label=f"robot {rb}")
    mark_events(ax, res)
    ax.set_xlabel("time $t$ (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    if legend:
        ax.legend(ncol=2)


def _per_axis_figure(res, var: str, ylabel: str, title: str):
    """One panel per joint of ``var`` for every robot (rows of at most :data:`MAX_COLS` panels);
    ``ylabel`` is formatted with ``a`` (the joint's 1-based label) and the joint's units ``u``, ``v``, ``f``
    (:func:`_units`)."""
    d = _dof(res)
    with style():
        fig, (axes,) = _joint_axes(d)
        for a, ax in enumerate(axes):
            _per_robot(ax, res, var, a, ylabel.format(a=_jlabel(res, a), **_units(res, a)),
                       f"({_letters(a)}) {_jname(res, a)}",
                       legend=a == _legend_panel(d))
        fig.suptitle(title)
    return fig


def _formation_times(t: np.ndarray, times: Sequence[float] | None) -> list[float]:
    if times is None:  # the initial positions are scattered: formations are drawn from t_end/4 on
        times = [float(x) for x in np.linspace(t[-1] / 4, t[-1], 4)]
    return list(times)


def _references(ds: Any) -> np.ndarray:
    """``x_{0,k(i)} + r_i`` of every robot, shape (time, robot, axis)."""
    leaders = list(ds["leader"].values)
    k = [leaders.index(c) for c in ds["cluster"].values]
    return ds["x0"].values[:, k, :] + ds["offsets"].values[None, :, :]


def fig5(res, times: Sequence[float] | None = None):
    """Fig. 5: paths of all robots and of the leaders + r, with the formations at several times.

    For the paper's two-link arm (d = 2) this is the paper's XY plot in joint space (q_i1 vs q_i2) with the
    formation outlines and the leaders (*) at ``times``. For any other number of joints there is no plane to
    draw the formations in: the figure shows instead the joint trajectories q_ij(t), one panel per joint,
    with each robot's reference x_0k + r_i dashed (black) and the robots' positions (dots) at ``times``.
    """
    if _dof(res) != 2:
        return _fig5_joints(res, times)
    plt = _plt()
    ds = res.ds
    t = ds["time"].values
    times = _formation_times(t, times)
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
        ax.set_xlabel(f"$q_{{i,1}}$ / X ({_units(res, 0)['u']})")
        ax.set_ylabel(f"$q_{{i,2}}$ / Y ({_units(res, 1)['u']})")
        ax.set_title("Fig. 5: cluster formation tracking on the XY plane\n(dots: initial positions; "
                     "formations and leaders (*) at t = " + ", ".join(f"{x:.1f}" for x in times) + " s)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(ncol=2, loc="upper right", fontsize=6.5)
    return fig


def _fig5_joints(res, times: Sequence[float] | None):
    """Fig. 5 for d != 2: q_ij(t) per joint, references x_0k + r_i dashed, formations (dots) at ``times``."""
    ds = res.ds
    d = _dof(res)
    t = ds["time"].values
    times = _formation_times(t, times)
    cols, styles = _colors(res)
    q = ds["q"].values
    ref = _references(ds)
    js = [int(np.argmin(np.abs(t - tt))) for tt in times]
    with style():
        fig, (axes,) = _joint_axes(d)
        for a, ax in enumerate(axes):
            for i, rb in enumerate(ds["robot"].values):
                ax.plot(t, q[:, i, a], color=cols[i], ls=styles[i], lw=0.9, label=f"robot {rb}")
            for i in range(q.shape[1]):
                ax.plot(t, ref[:, i, a], color="k", lw=0.6, ls=(0, (4, 2)), alpha=0.55,
                        label="$x_{0,k}+r_i$" if i == 0 else None)
            for j in js:
                ax.axvline(t[j], color="0.5", lw=0.6, ls=":", zorder=0)
                ax.scatter(np.full(q.shape[1], t[j]), q[j, :, a], c=cols, s=9, zorder=3)
            ax.set_xlabel("time $t$ (s)")
            ax.set_ylabel(f"$q_{{i,{_jlabel(res, a)}}}$ ({_units(res, a)['u']})")
            ax.set_title(f"({_letters(a)}) {_jname(res, a)}")
            if a == _legend_panel(d):
                ax.legend(ncol=2, fontsize=6.5)
        at = ", ".join(f"{t[j]:.1f}" for j in js)
        sep = "\n" if d == 1 else "; "
        fig.suptitle(f"Fig. 5: cluster formation tracking in joint space ({_joints(d)})\n(dashed: references "
                     f"$x_{{0,k}}+r_i${sep}dots: formations at t = {at} s)")
    return fig


def fig6(res):
    """Fig. 6: tracking errors e_i, observer errors x~_i and local errors e^_i, one panel per joint each
    (three blocks of rows; for d = 2: (a, b), (c, d), (e, f) as in the paper)."""
    d = _dof(res)
    rows = (("e", "$e_{{i,{a}}}$ ({u})", "tracking error"),
            ("xtilde", "$\\tilde x_{{i,{a}}}$ ({u})", "observer error"),
            ("e_hat", "$\\hat e_{{i,{a}}}$ ({u})", "local error"))
    with style():
        fig, axes = _joint_axes(d, groups=3, row_h=8 / 3)
        for g, (var, ylabel, what) in enumerate(rows):
            for a in range(d):
                _per_robot(axes[g][a], res, var, a, ylabel.format(a=_jlabel(res, a), **_units(res, a)),
                           f"({_letters(g * d + a)}) {what}, {_jname(res, a)}", legend=g == 0 and a == _legend_panel(d))
        fig.suptitle("Fig. 6: tracking, observer and local errors")
    return fig


def fig7(res, band: float = 0.1):
    """Fig. 7: e_i zoomed on the ±band, with the time of entry marked (one panel per joint)."""
    from .metrics import tracking_time

    t_in = tracking_time(res.ds, band)
    fig = _per_axis_figure(res, "e", "$e_{{i,{a}}}$ ({u})", f"Fig. 7: tracking errors within ±{band:g}")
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
    """Fig. 8: velocity tracking errors ė_i = q̇_i − v_{0,k} (one panel per joint)."""
    return _per_axis_figure(res, "ed", "$\\dot e_{{i,{a}}}$ ({v})", "Fig. 8: velocity tracking errors")


def _no_data_panel(ax, text: str) -> None:
    ax.set_axis_off()
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, fontsize=9, color="0.3")


def fig9(res):
    """Fig. 9: ‖K̂_i‖_F (from ``Khat_norm`` or ``Khat``) and ϖ̂_i (neural adaptive parameters).

    A controller without them (``pd-consensus``, ``ntsm``) gets a single panel saying so; one that has only
    one of the two gets that one and a note in place of the other.
    """
    plt = _plt()
    ds = res.ds
    t = ds["time"].values
    cols, styles = _colors(res)
    kind = _controller_kind(ds)
    has_k, has_v = "Khat_norm" in ds or "Khat" in ds, "varpi" in ds
    with style():
        if not (has_k or has_v):
            fig, ax = plt.subplots(figsize=(6.0, 2.4), constrained_layout=True)
            _no_data_panel(ax, f"no adaptive parameters for controller {kind}\n"
                               "(neither $\\hat K_i$ nor $\\hat\\varpi_i$ recorded)")
            fig.suptitle("Fig. 9: neural adaptive parameters")
            return fig
        fig, axes = plt.subplots(1, 2, figsize=(9, 3.6), constrained_layout=True)
        if has_k:
            kn = khat_norm(ds)
            for i, rb in enumerate(ds["robot"].values):
                axes[0].plot(t, kn[:, i], color=cols[i], ls=styles[i], label=f"robot {rb}")
            axes[0].set_ylabel("$\\|\\hat K_i\\|_F$ (N m)")
            axes[0].legend(ncol=2)
        else:
            _no_data_panel(axes[0], f"no RBF weights $\\hat K_i$ for controller {kind}")
        if has_v:
            for i, rb in enumerate(ds["robot"].values):
                axes[1].plot(t, ds["varpi"].values[:, i], color=cols[i], ls=styles[i],
                             label=None if has_k else f"robot {rb}")
            axes[1].set_ylabel("$\\hat\\varpi_i$ (N m)")
            if not has_k:
                axes[1].legend(ncol=2)
        else:
            _no_data_panel(axes[1], f"no adaptive bound $\\hat\\varpi_i$ for controller {kind}")
        axes[0].set_title("(a) RBF weights")
        axes[1].set_title("(b) adaptive bound")
        for ax in axes:
            ax.set_xlabel("time $t$ (s)")
        fig.suptitle("Fig. 9: neural adaptive parameters")
    return fig


def fig10(res):
    """Fig. 10: NN approximation error ε_i = F_i − K̂_iᵀφ_i (one panel per joint). A controller that records no
    ``eps`` (no learned part) gets the lumped uncertainty F_i itself, titled so."""
    if "eps" not in res.ds:
        return _per_axis_figure(res, "F", "$F_{{i,{a}}}$ ({f})",
                                f"Fig. 10: lumped uncertainty F_i (controller {_controller_kind(res.ds)} has no "
                                "learned part, so no ε_i)")
    return _per_axis_figure(res, "eps", "$\\varepsilon_{{i,{a}}}$ ({f})",
                            "Fig. 10: RBF approximation error of the lumped uncertainty")


def fig11(res_comp, res_nocomp, robot: int = 0):
    """Fig. 11: τ of one robot without and with deadzone compensation.

    For d = 2 the paper's layout: (a) without, (b) with compensation, both joints in each panel. For any other
    number of joints one panel per joint (rows of at most :data:`MAX_COLS`), each overlaying the two runs.
    ``res_nocomp`` is the ``ft-no-compensation`` companion run (same scenario and seed); ``robot`` is 0-based.
    """
    d = _dof(res_comp)
    if _dof(res_nocomp) != d:
        raise ValueError(f"fig11: the companion run has {_dof(res_nocomp)} joints, the result {d}")
    if d != 2:
        return _fig11_joints(res_comp, res_nocomp, robot)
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


def _fig11_joints(res_comp, res_nocomp, robot: int):
    d = _dof(res_comp)
    rb = res_comp.ds["robot"].values[robot]
    with style():
        fig, (axes,) = _joint_axes(d)
        for a, ax in enumerate(axes):
            for res, c, lab, lw in ((res_nocomp, "C3", "without compensation (ft-no-compensation)", 0.8),
                                    (res_comp, "C0", f"with compensation ({_controller_kind(res_comp.ds)})", 1.1)):
                ax.plot(res.ds["time"].values, res.ds["tau"].values[:, robot, a], color=c, lw=lw, label=lab)
            ax.set_xlabel("time $t$ (s)")
            ax.set_ylabel(f"$\\tau_{{{rb},{_jlabel(res_comp, a)}}}$ ({_units(res_comp, a)['f']})")
            ax.set_title(f"({_letters(a)}) {_jname(res_comp, a)}")
            if a == 0:
                ax.legend()
        fig.suptitle(f"Fig. 11: control torque of robot {rb} with and without deadzone compensation")
    return fig


def arms(res, times: Sequence[float] | None = None):
    """The arms in 3-D at a few times (URDF robots): their meshes posed by q(t), coloured by cluster."""
    from .scene3d import draw_arms, robot_of

    plt = _plt()
    robot = robot_of(res)
    ds = res.ds
    t = ds["time"].values
    times = [t[0], t[-1] / 5, t[-1]] if times is None else list(times)
    q = ds["q"].values
    cols, _ = _colors(res)
    fig = plt.figure(figsize=(5.2 * len(times), 4.6), constrained_layout=True)
    for n, tt in enumerate(times):
        ax = fig.add_subplot(1, len(times), n + 1, projection="3d")
        j = int(np.argmin(np.abs(t - tt)))
        draw_arms(ax, res, robot, q[j], cols)
        ax.view_init(elev=20, azim=-65)
        ax.set_title(f"({_letters(n)}) t = {t[j]:.2f} s, max$|e|$ = {np.abs(ds['e'].values[j]).max():.3f} rad")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m)")
    fig.suptitle(f"{ds.attrs.get('scenario_name', '')}: {q.shape[1]} arms from the URDF, coloured by cluster")
    return fig


def events(res):
    """The run against its events: max_i |e_i|(t) and, per cluster, max |x̃| (log scales), with the events
    marked and listed (runs with ``[[events]]``)."""
    import json

    plt = _plt()
    ds = res.ds
    t = ds["time"].values
    e = np.abs(ds["e"].values).max(axis=(1, 2))
    xt = np.abs(ds["xtilde"].values).max(axis=2)
    cl = ds["cluster"].values
    cols, _ = _colors(res)
    labels = json.loads(ds.attrs.get("event_labels", "[]"))
    base = int(ds.attrs.get("index_base", 0))
    with style():
        fig, axes = plt.subplots(1, 2, figsize=(12, 4.4), constrained_layout=True, sharex=True)
        axes[0].semilogy(t, np.maximum(e, 1e-12), color="k", lw=1.0)
        axes[0].set_ylabel(rf"$\max_i\,|e_i|$ ({_common_unit(res)})")
        axes[0].set_title("(a) tracking error, worst robot and joint")
        for c in np.unique(cl):
            i0 = int(np.flatnonzero(cl == c)[0])
            axes[1].semilogy(t, np.maximum(xt[:, cl == c].max(axis=1), 1e-12), color=cols[i0], lw=1.0,
                             label=f"cluster {c}")
        axes[1].set_ylabel(rf"$\max_{{i\in V_k}}|\tilde x_i|$ ({_common_unit(res)})")
        axes[1].set_title("(b) observer error per cluster")
        # the legend and the list of events beside the panels, where no curve of any scenario can be
        axes[1].legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
        for ax in axes:
            mark_events(ax, res)
            ax.set_xlabel("time $t$ (s)")
        text = "\n".join(f"E{k + base}: {lab}" for k, lab in enumerate(labels))
        fig.suptitle(f"{ds.attrs.get('scenario_name', '')}: the run against its events")
        axes[1].text(1.02, 0.0, text, transform=axes[1].transAxes, ha="left", va="bottom", fontsize=6.5,
                     bbox={"boxstyle": "round", "fc": "white", "ec": "0.7", "alpha": 0.9})
    return fig


def _is_urdf(res) -> bool:
    try:
        return res.scenario.robots.model == "urdf"
    except Exception:
        return False


FIGURES = {"fig5": fig5, "fig6": fig6, "fig7": fig7, "fig8": fig8, "fig9": fig9, "fig10": fig10}


def save_figures(res, out: str | Path, baseline=None, formats: Sequence[str] = ("png", "pdf")) -> list[Path]:
    """Write Figs. 5-10 (and Fig. 11 when the ``ft-no-compensation`` run is given) as PNG and PDF."""
    plt = _plt()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    figs = {name: f(res) for name, f in FIGURES.items()}
    if _is_urdf(res):
        figs["arms"] = arms(res)
    if "event_starts" in res.ds.attrs:
        figs["events"] = events(res)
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
    """GIF (and MP4 where ffmpeg exists) of the run.

    For URDF arms: the arms in 3-D, their meshes posed by q(t) (:mod:`cftlab.scene3d`). For the paper's
    two-link arm (d = 2): the formations moving on the XY plane (q_i1, q_i2), with the
    leaders and the formation outlines. For any other number of joints there is no plane to draw the
    formations in, so the animation shows the per-joint tracking errors e_ij(t) (one panel per joint, rows of
    at most :data:`MAX_COLS`) being traced up to the current time: the formation is reached when every
    trace has settled at zero.
    """
    plt = _plt()
    ds = res.ds
    t = ds["time"].values
    idx_frames = np.unique(np.linspace(0, len(t) - 1, min(frames, len(t))).astype(int))
    with style():
        if _is_urdf(res):
            fig, update = _animation_arms(plt, res, idx_frames)
        elif _dof(res) == 2:
            fig, update = _animation_xy(plt, res, idx_frames)
        else:
            fig, update = _animation_joints(res, idx_frames)
        return _save_animation(plt, fig, update, len(idx_frames), out, fps, mp4)


def _save_animation(plt, fig, update, n_frames: int, out: str | Path, fps: int, mp4: bool) -> list[Path]:
    from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter

    anim = FuncAnimation(fig, update, frames=n_frames, blit=False)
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


def _animation_xy(plt, res, idx_frames: np.ndarray):
    """The d = 2 formation animation on the XY plane: (figure, update function)."""
    ds = res.ds
    t = ds["time"].values
    q, x0 = ds["q"].values, ds["x0"].values
    cl = ds["cluster"].values
    leaders = list(ds["leader"].values)
    cols, _ = _colors(res)
    fig, ax = plt.subplots(figsize=(5.5, 5.2), constrained_layout=True)
    lo = np.minimum(q.reshape(-1, 2).min(0), x0.reshape(-1, 2).min(0)) - 0.3
    hi = np.maximum(q.reshape(-1, 2).max(0), x0.reshape(-1, 2).max(0)) + 0.3
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel(f"$q_{{i,1}}$ / X ({_units(res, 0)['u']})")
    ax.set_ylabel(f"$q_{{i,2}}$ / Y ({_units(res, 1)['u']})")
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

    return fig, update


def _animation_joints(res, idx_frames: np.ndarray):
    """The d != 2 animation: per-joint tracking errors e_ij traced up to the current time."""
    from matplotlib.lines import Line2D

    ds = res.ds
    d = _dof(res)
    t = ds["time"].values
    e = ds["e"].values
    cl = ds["cluster"].values
    cols, styles = _colors(res)
    fig, (axes,) = _joint_axes(d, row_h=2.8)
    lines, heads = [], []
    for a, ax in enumerate(axes):
        lo, hi = float(np.nanmin(e[:, :, a])), float(np.nanmax(e[:, :, a]))
        pad = 0.08 * max(hi - lo, 1e-3)
        ax.set_xlim(t[0], t[-1])
        ax.set_ylim(lo - pad, hi + pad)
        ax.axhline(0.0, color="0.4", lw=0.6)
        lines.append([ax.plot([], [], color=cols[i], ls=styles[i], lw=0.9)[0] for i in range(e.shape[1])])
        heads.append(ax.scatter(np.zeros(e.shape[1]), e[0, :, a], c=cols, s=10, zorder=3))
        ax.set_xlabel("time $t$ (s)")
        ax.set_ylabel(f"$e_{{i,{_jlabel(res, a)}}}$ ({_units(res, a)['u']})")
        ax.set_title(f"({_letters(a)}) {_jname(res, a)}")
    uniq = list(dict.fromkeys(cl.tolist()))
    proxies = [Line2D([], [], color=cols[int(np.flatnonzero(cl == c)[0])], label=f"cluster {c}") for c in uniq]
    axes[_legend_panel(d)].legend(handles=proxies, loc="upper right")
    title = fig.suptitle("")

    def update(fi: int):
        j = idx_frames[fi]
        for a in range(d):
            for i, ln in enumerate(lines[a]):
                ln.set_data(t[:j + 1], e[:j + 1, i, a])
            heads[a].set_offsets(np.column_stack([np.full(e.shape[1], t[j]), e[j, :, a]]))
        title.set_text(f"tracking errors $e_i = q_i - r_i - x_{{0,k}}$, t = {t[j]:.2f} s\n({_joints(d)}: "
                       "one panel per joint; the XY formation view is for d = 2)")
        return [title, *heads, *(ln for row in lines for ln in row)]

    return fig, update


def _animation_arms(plt, res, idx_frames: np.ndarray):
    """The URDF animation: the arms in 3-D, posed by q(t), with the worst tracking error in the title."""
    from .scene3d import draw_arms, robot_of

    robot = robot_of(res)
    ds = res.ds
    t, q, e = ds["time"].values, ds["q"].values, ds["e"].values
    cols, _ = _colors(res)
    fig = plt.figure(figsize=(7.5, 5.6), constrained_layout=True)
    ax = fig.add_subplot(1, 1, 1, projection="3d")
    ax.view_init(elev=22, azim=-60)
    title = fig.suptitle("")

    def update(fi: int):
        j = idx_frames[fi]
        for c in list(ax.collections):
            c.remove()
        draw_arms(ax, res, robot, q[j], cols)
        title.set_text(f"{ds.attrs.get('scenario_name', '')}: t = {t[j]:.2f} s, max|e| = {np.abs(e[j]).max():.3f} rad")
        return [title, *ax.collections]

    return fig, update
