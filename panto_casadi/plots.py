"""Figures of the reports. Each function returns a matplotlib Figure; the caller saves it."""

from __future__ import annotations

import numpy as np


def _plt():
    """matplotlib.pyplot, imported on the first figure: its 0.4 s are not paid by a run that
    draws none (a library call, an error on bad input, --help)."""
    import matplotlib

    matplotlib.use("Agg")  # headless: reports are files, never windows
    import matplotlib.pyplot as plt

    return plt


def preload() -> None:
    """Import matplotlib and draw one small figure with text and mathtext into memory: the
    first figure of a process otherwise pays for loading pyplot and the fonts (~0.5 s), which a
    worker can do while the run computes (:class:`panto_casadi.runfiles.Figures`)."""
    import io

    plt = _plt()
    fig, ax = plt.subplots(figsize=(1, 1))
    ax.set_xlabel(r"$\alpha_1$ [deg]")
    ax.set_title("0")
    fig.savefig(io.BytesIO(), format="png", dpi=20)
    plt.close(fig)


def _margins(fig, left_in: float = 0.95, hspace: float = 0.12) -> None:
    """Fixed margins in inches (axis labels, tick labels, a title line): the layout a tight
    bounding box would find for these figures, without the extra draw that measuring it costs
    (on a 20 000-sample waveform that draw is most of the figure's time)."""
    w, h = fig.get_size_inches()
    fig.subplots_adjust(left=left_in / w, right=1 - 0.25 / w, bottom=0.55 / h,
                        top=1 - 0.4 / h, hspace=hspace)


def torques(alpha1_deg, T_ext, T_g, T_fy, op_deg: float, contact_deg: float):
    """The paper's Fig. 9: torque components of eq. (13) over the working range."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.2))
    ax.plot(alpha1_deg, T_ext, label=r"$T_{ext}$")
    ax.plot(alpha1_deg, T_g, label=r"$T_g$")
    ax.plot(alpha1_deg, T_fy, label=r"$T_{fy}$")
    ax.plot(alpha1_deg, np.asarray(T_ext) + T_g + T_fy, "k", lw=2, label="sum")
    ax.axhline(0, color="0.6", lw=0.8)
    ax.axvline(contact_deg, color="0.6", ls=":", lw=1)
    ax.axvline(op_deg, color="C3", ls="--", lw=1, label=rf"steady state {op_deg:.2f}°")
    ax.set_xlabel(r"$\alpha_1$ [deg]")
    ax.set_ylabel("torque [N m]")
    ax.set_title("PAM torques about axis 1 (eq. 13)")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    _margins(fig)
    return fig


def coefficients(alpha1_deg, coeffs: dict, op_deg: float):
    """Coefficients of eq. (6) over the working range, one panel each."""
    plt = _plt()
    units = {"J_alpha": "kg m²", "h_alpha": "kg m²", "k_y": "kg m", "h_y": "kg m",
             "D_alpha": "N m s/rad"}
    labels = {"J_alpha": r"$J_\alpha$", "h_alpha": r"$h_\alpha$", "k_y": r"$k_y$",
              "h_y": r"$h_y$", "D_alpha": r"$D_\alpha$"}
    fig, axes = plt.subplots(len(coeffs), 1, figsize=(7, 1.7 * len(coeffs)), sharex=True)
    for ax, (name, v) in zip(axes, coeffs.items()):
        ax.plot(alpha1_deg, v)
        ax.axvline(op_deg, color="C3", ls="--", lw=1)
        ax.set_ylabel(f"{labels[name]} [{units[name]}]", fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel(r"$\alpha_1$ [deg]")
    axes[0].set_title("PAM coefficients of eq. (6)")
    fig.align_ylabels(axes)
    _margins(fig)
    return fig


def step(t, y5, alpha1_deg, title: str):
    """The step response: y5(t) - Y5 and alpha1(t)."""
    plt = _plt()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    a1.plot(t, 1e3 * np.asarray(y5), lw=0.8)
    a1.set_ylabel(r"$y_5 - Y_5$ [mm]")
    a1.set_title(title)
    a1.grid(alpha=0.3)
    a2.plot(t, alpha1_deg, lw=0.8, color="C1")
    a2.set_ylabel(r"$\alpha_1$ [deg]")
    a2.set_xlabel("t [s]")
    a2.grid(alpha=0.3)
    _margins(fig)
    return fig


def fit(t, y_ref, y_prm, title: str):
    """The paper's Fig. 10: reference and fitted PRM waveform, and their residual."""
    plt = _plt()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True,
                                 gridspec_kw={"height_ratios": [3, 1]})
    a1.plot(t, 1e3 * np.asarray(y_ref), lw=1.2, label=r"reference $y_5$ (PAM)")
    a1.plot(t, 1e3 * np.asarray(y_prm), "--", lw=1.0, label=r"PRM $y_1$")
    a1.set_ylabel("displacement [mm]")
    a1.set_title(title)
    a1.legend(loc="upper right")  # "best" scans every sample of both lines: ~1/3 of the draw
    a1.grid(alpha=0.3)
    a2.plot(t, 1e3 * (np.asarray(y_ref) - np.asarray(y_prm)), lw=0.8, color="C3")
    a2.set_ylabel("residual [mm]")
    a2.set_xlabel("t [s]")
    a2.grid(alpha=0.3)
    _margins(fig)
    return fig


def frf(f_hz, H_pam, H_prm, title: str, modes_pam=(), modes_prm=()):
    """Receptance at the panhead of both models: magnitude [dB re 1 m/N] and phase [deg].

    ``modes_*`` are natural frequencies [Hz], marked as vertical lines.
    """
    plt = _plt()
    from .analysis.frf import FrequencyResponse

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True,
                                 gridspec_kw={"height_ratios": [3, 2]})
    for H, style, label, modes, color in ((H_pam, "-", "PAM (linearized)", modes_pam, "C0"),
                                          (H_prm, "--", "PRM (identified)", modes_prm, "C1")):
        H = np.asarray(H)
        a1.semilogx(f_hz, FrequencyResponse.db(H), style, color=color, lw=1.2, label=label)
        a2.semilogx(f_hz, FrequencyResponse.phase_deg(H), style, color=color, lw=1.2)
        for fn in modes:
            a1.axvline(fn, color=color, ls=":", lw=0.8)
    a1.set_ylabel(r"$|H|$ [dB re 1 m/N]")
    a1.set_title(title)
    a1.legend(loc="best")
    a1.grid(alpha=0.3, which="both")
    a2.set_ylabel("phase [deg]")
    a2.set_xlabel("frequency [Hz]")
    a2.grid(alpha=0.3, which="both")
    _margins(fig)
    return fig


def frf_fit(f_hz, H_data, curves, title: str, data_label: str = "data",
            data_markers: bool = True):
    """A receptance fit: the data and the fitted models' receptances at the data's frequencies
    in magnitude [dB re 1 m/N] and phase [deg], and each model's magnitude error against the
    data [dB]. ``curves`` is a list of (label, H [m/N, complex] at f_hz)."""
    plt = _plt()
    from .analysis.frf import FrequencyResponse

    fr = FrequencyResponse
    fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(8, 7.5), sharex=True,
                                     gridspec_kw={"height_ratios": [3, 2, 1.4]})
    H_data = np.asarray(H_data)
    style = dict(ls="none", marker=".", ms=3) if data_markers else dict(lw=2.2, alpha=0.45)
    a1.semilogx(f_hz, fr.db(H_data), color="0.25", label=data_label, **style)
    a2.semilogx(f_hz, fr.phase_deg(H_data), color="0.25", **style)
    for i, (label, H) in enumerate(curves):
        H = np.asarray(H)
        color, ls = f"C{i}", ("-", "--", "-.")[i % 3]
        a1.semilogx(f_hz, fr.db(H), ls, color=color, lw=1.1, label=label)
        # the phase as the data's plus the wrapped difference: the same branch as the data
        a2.semilogx(f_hz, fr.phase_deg(H_data) + np.rad2deg(np.angle(H / H_data)), ls,
                    color=color, lw=1.1)
        a3.semilogx(f_hz, fr.db(H) - fr.db(H_data), ls, color=color, lw=0.9)
    a1.set_ylabel(r"$|H|$ [dB re 1 m/N]")
    a1.set_title(title)
    a1.legend(loc="best", fontsize=8)
    a2.set_ylabel("phase [deg]")
    a3.set_ylabel("error [dB]")
    a3.set_xlabel("frequency [Hz]")
    for ax in (a1, a2, a3):
        ax.grid(alpha=0.3, which="both")
    fig.align_ylabels((a1, a2, a3))
    _margins(fig)
    return fig


def sweep(height, params: dict, nrmse, title: str, default_height: float | None = None):
    """Identified PRM parameters and fit error over the working height.

    ``params`` maps each name (m_a, K_c, D_c, F_c) to (values, unit); failed heights are NaN.
    """
    plt = _plt()
    names = list(params)
    fig, axes = plt.subplots(len(names) + 1, 1, figsize=(7, 1.8 * (len(names) + 1)),
                             sharex=True)
    h = np.asarray(height, dtype=float)
    series = [(n, v, u) for n, (v, u) in params.items()]
    series.append(("nrmse", 100 * np.asarray(nrmse, dtype=float), "%"))
    for ax, (name, v, unit) in zip(axes, series):
        ax.plot(h, v, "o-")
        if default_height is not None:
            ax.axvline(default_height, color="C3", ls="--", lw=1)
        ax.set_ylabel(f"{name} [{unit}]", fontsize=9)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel(r"working height $Y_5$ [m]")
    axes[0].set_title(title)
    fig.align_ylabels(axes)
    _margins(fig)
    return fig


def _by_speed(runs):
    speeds = sorted({r.speed_kmh for r in runs})
    return speeds, {v: [r for r in runs if r.speed_kmh == v] for v in speeds}


def contact_force(runs, title: str):
    """Filtered contact force [N] over the position [m], one panel per speed, one line per
    pantograph; the analysis section shaded."""
    plt = _plt()
    speeds, by = _by_speed(runs)
    fig, axes = plt.subplots(len(speeds), 1, figsize=(9, 2.6 * len(speeds) + 0.6),
                             sharex=True, squeeze=False)
    for ax, v in zip(axes[:, 0], speeds):
        for r in by[v]:
            res = r.result
            ax.plot(res.x, res.force_filtered, lw=0.9, label=r.name)
        lo, hi = by[v][0].result.section
        ax.axvspan(lo, hi, color="0.92", zorder=0)
        # Scale to the line away from its pinned ends, where the run-in/run-out transients
        # (hundreds of newtons at the last mast) would flatten everything else.
        inner = [r.result.force_filtered[(r.result.x > r.result.support_x[1])
                                            & (r.result.x < r.result.support_x[-2])]
                 for r in by[v]]
        inner = np.concatenate([f for f in inner if f.size]) if any(f.size for f in inner) \
            else np.array([0.0, 1.0])
        pad = 0.1 * (inner.max() - inner.min() + 1e-9)
        ax.set_ylim(inner.min() - pad, inner.max() + pad)
        ax.set_ylabel("contact force [N]")
        ax.set_title(f"{v:g} km/h", fontsize=9)
        ax.legend(fontsize=8, loc="upper right")
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("position along the line [m] (shaded: analysis section; scaled to "
                           "the spans between the first and last inner masts)")
    fig.suptitle(f"{title}: contact force, low-pass {by[speeds[0]][0].result.filter_hz:g} Hz")
    fig.tight_layout()
    return fig


def uplift(runs, title: str):
    """Contact-wire uplift [mm] at the masts inside the section over time, per run."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 4))
    for r in runs:
        res = r.result
        lo, hi = res.section
        masts = (res.support_x >= lo - 1e-9) & (res.support_x <= hi + 1e-9)
        ax.plot(res.t, 1e3 * res.uplift[:, masts].max(axis=1), lw=0.9,
                label=f"{r.name}, {r.speed_kmh:g} km/h")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("largest uplift at the section's masts [mm]")
    ax.set_title(f"{title}: uplift at the supports")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def force_spectrum(runs, title: str):
    """Amplitude spectrum [N] of the raw contact force in the section, 0-30 Hz."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 4))
    for r in runs:
        res = r.result
        lo, hi = res.section
        sel = (res.x >= lo) & (res.x <= hi)
        F = res.force[sel] - res.force[sel].mean()
        amp = 2 * np.abs(np.fft.rfft(F * np.hanning(F.size))) / (0.5 * F.size)
        f = np.fft.rfftfreq(F.size, res.dt)
        keep = f <= 30
        ax.semilogy(f[keep], np.maximum(amp[keep], 1e-6), lw=0.9,
                    label=f"{r.name}, {r.speed_kmh:g} km/h")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("amplitude [N] (Hann window)")
    ax.set_title(f"{title}: contact-force spectrum in the analysis section")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    return fig


def interaction_sweep(rows, limits, title: str):
    """The curves engineers read against speed, one line per pantograph: mean contact force
    with its target curve and band, sigma with its limit, statistical maximum and minimum with
    the floor, uplift at the steady arm with its limit. ``rows``: dicts with pantograph,
    speed_kmh and the statistics; ``limits``: {speed: assessment.limits(...)} or None."""
    plt = _plt()
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
    names = list(dict.fromkeys(r["pantograph"] for r in rows))
    speeds = sorted(limits) if limits else []
    lim = {k: np.array([limits[v][k] for v in speeds]) for k in
           (next(iter(limits.values())) if limits else {})}
    for name in names:
        rs = sorted((r for r in rows if r["pantograph"] == name), key=lambda r: r["speed_kmh"])
        v = [r["speed_kmh"] for r in rs]
        line, = axes[0, 0].plot(v, [r["mean_N"] for r in rs], "o-", ms=3, label=name)
        col = line.get_color()
        axes[0, 1].plot(v, [r["std_N"] for r in rs], "o-", ms=3, color=col, label=name)
        axes[1, 0].plot(v, [r["stat_max_N"] for r in rs], "o-", ms=3, color=col,
                        label=f"{name}: mean + 3 sigma")
        axes[1, 0].plot(v, [r["stat_min_N"] for r in rs], "s--", ms=3, color=col,
                        label=f"{name}: mean - 3 sigma")
        axes[1, 1].plot(v, [r["uplift_max_mm"] for r in rs], "o-", ms=3, color=col, label=name)
    if speeds:
        axes[0, 0].plot(speeds, lim["mean_target_N"], "k-", lw=1, label="target F_m(v)")
        axes[0, 0].fill_between(speeds, lim["mean_low_N"], lim["mean_high_N"], color="0.9",
                                zorder=0, label="accepted band")
        axes[0, 1].plot(speeds, lim["std_max_N"], "k--", lw=1, label="limit 0.3 F_m")
        axes[1, 0].plot(speeds, lim["stat_min_floor_N"], "k--", lw=1,
                        label="statistical minimum floor")
        axes[1, 1].plot(speeds, lim["uplift_limit_mm"], "k--", lw=1, label="limit")
    for ax, ylabel in zip(axes.ravel(), ("mean contact force [N]", "standard deviation [N]",
                                         "statistical max / min [N]",
                                         "max. uplift at steady arm [mm]")):
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    for ax in axes[1]:
        ax.set_xlabel("speed [km/h]")
    fig.suptitle(f"{title}: speed sweep")
    fig.tight_layout()
    return fig
