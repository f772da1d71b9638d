"""identify's report: the identified values beside the paper's Table 2, their intervals, the
fit, and the frequency-domain and both-domain tables. Each function returns the text."""

from __future__ import annotations

import math

from .. import pipeline
from ..estimation.identify import IdentifyResult
from ..models.prm import PARAM_UNITS as UNITS
from ..results import PAPER_TABLE2, frequency_flags, time_flags


def time_domain(run: pipeline.IdentifyRun) -> str:
    """The report of a time-domain run: header, :func:`prm_table` and the frf line."""
    refs = run.references
    source = "PAM" if refs.source == "pam" else "measurement"
    out = [f"PRM of {run.config.name} identified from the {source} step response "
           f"(delta_Fy = {refs.damped.delta_Fy:g} N)",
           prm_table(run.result, run.validation.uncertainty,
                     table2=refs.source == "pam" and run.config.paper_table2)]
    out += [f"FLAG {flag}" for flag in time_flags(run)]  # plausibility: shown, exit 0
    if run.validation.frf is not None:
        frf = run.validation.frf.summary()
        fp, fr_ = frf["pam_resonances_Hz"], frf["prm_resonances_Hz"]
        out.append(f"frf: resonances PAM {fp[0]:.3f}, {fp[1]:.3f} Hz; PRM {fr_[0]:.3f}, "
                   f"{fr_[1]:.3f} Hz; largest magnitude error "
                   f"{frf['max_magnitude_error_dB']:.2f} dB at "
                   f"{frf['max_magnitude_error_at_Hz']:.3f} Hz (0.1-20 Hz)")
    return "\n".join(out)


def report(run) -> str:
    """The report of any successful :func:`pipeline.run_identify` run."""
    if isinstance(run, pipeline.BothDomains):
        return both_domains(run.time.config, run)
    if isinstance(run, pipeline.FrequencyFit):
        return frequency(run.config, run)
    return time_domain(run)


def prm_table(res: IdentifyResult, unc=None, table2: bool = True) -> str:
    """The identified values, beside the paper's Table 2 (a DSA150 modelled by the PAM) when
    ``table2``; with ``unc`` (analysis.uncertainty.Uncertainty) also each parameter's standard
    error and its white-noise and robust 95 % intervals."""
    out: list[str] = []
    add = out.append
    p = res.prm
    iv = (f"{'std':>11}{'95 % interval (*)':>26}{'robust 95 % (**)':>26}" if unc is not None
          else "")
    # without Table 2 its 27 columns stay blank: the fixed rows' "(fixed)" sits there
    t2 = f"{'paper Table 2':>16}{'deviation':>11}" if table2 else f"{'':27}"
    add(f"{'':6}{'identified':>14}{iv}{t2}  unit")
    for i, k in enumerate(("m_a", "K_c", "D_c", "F_c")):
        v, ref = getattr(p, k), PAPER_TABLE2[k]
        iv = ""
        if unc is not None:
            lo, hi = unc.ci95[i]
            rlo, rhi = unc.ci95_hac[i]
            iv = (f"{unc.std[i]:11.3g}{f'[{lo:.6g}, {hi:.6g}]':>26}"
                  f"{f'[{rlo:.6g}, {rhi:.6g}]':>26}")
        t2 = f"{ref:16.5g}{100 * (v / ref - 1):+10.1f}%" if table2 else f"{'':27}"
        add(f"{k:6}{v:14.5g}{iv}{t2}  {UNITS[k]}")
    pad = " " * 63 if unc is not None else ""
    for k in ("m_b", "K_d", "D_d"):
        add(f"{k:6}{getattr(p, k):14.5g}{pad}{'(fixed)':>16}{'':11}  {UNITS[k]}")
    add(f"{'F_ext':6}{res.F_ext_N:14.5g}{pad}{'(eq. 15)':>16}{'':11}  N")
    add(f"fit: rms {1e3 * res.fit['rms_m']:.3f} mm, nrmse {100 * res.fit['nrmse']:.2f} % of "
        f"peak-to-peak; solver {res.solver['iterations']} IPOPT iterations, "
        f"{res.solver['wall_s']:.2f} s")
    if unc is not None:
        add(f"(*) Gauss-Newton, white-noise residual s = {1e3 * unc.sigma_m:.3f} mm, "
            f"N = {unc.n}; residual lag-1 autocorrelation {unc.lag1_autocorrelation:.4f}.\n"
            f"(**) robust to autocorrelated (coloured) noise: Newey-West on prewhitened "
            f"scores. Neither bounds the bias of a model error.")
    return "\n".join(out)


#: Unit of each chain parameter by the first letter of its name.
_CHAIN_UNITS = {"m": "kg", "k": "N/m", "c": "N s/m", "F": "N"}


def _chain_role(name: str, n: int) -> str:
    """What a chain parameter is: 'panhead', 'm2-ground', ..."""
    if name == "F_c":
        return f"dry friction of m{n}"
    i = int(name[1:])
    if name[0] == "m":
        return "panhead" if i == 1 else ("lowest mass" if i == n else "")
    return f"m{i}-" + ("ground" if i == n else f"m{i + 1}")


def chain_table(ff: pipeline.FrequencyFit) -> str:
    """A chain fitted to a measured receptance: estimates, standard errors, 95 % intervals."""
    out: list[str] = []
    add = out.append
    res, chain = ff.fit, ff.fit.chain
    add(f"{'':6}{'identified':>14}{'std':>11}{'95 % interval (*)':>28}  {'unit':6} element")
    for name, v in zip(chain.names, chain.as_vector()):
        unit, role = _CHAIN_UNITS[name[0]], _chain_role(name, chain.n)
        if name in res.free:
            i = res.free.index(name)
            lo, hi = res.ci95[i]
            iv = f"{res.std[i]:11.3g}{f'[{lo:.6g}, {hi:.6g}]':>28}"
        else:
            why = "(fixed)" if name in res.fixed else "(not fitted, 0)"
            iv = f"{'':11}{why:>28}"
        add(f"{name:6}{v:14.6g}{iv}  {unit:6} {role}".rstrip())
    if ff.prm is not None:
        p = ff.prm
        add(f"as the PRM: m_a {p.m_a:.6g} kg, K_c {p.K_c:.6g} m/N, D_c {p.D_c:.6g} N s/m, "
            f"m_b {p.m_b:.6g} kg, K_d {p.K_d:.6g} m/N, D_d {p.D_d:.6g} N s/m, "
            f"F_c {p.F_c:.6g} N")
    return "\n".join(out)


def frequency_prm_table(ff: pipeline.FrequencyFit) -> str:
    """The PAM's PRM fitted in frequency, beside the paper's Table 2."""
    out: list[str] = []
    add = out.append
    res, p = ff.fit, ff.prm
    table2 = ff.config is not None and ff.config.paper_table2  # only the paper's pantograph
    add(f"{'':6}{'identified':>14}{'std':>11}{'95 % interval (*)':>28}"
        + (f"{'paper Table 2':>16}{'deviation':>11}" if table2 else f"{'':27}") + "  unit")
    for k in ("m_a", "K_c", "D_c", "F_c"):
        v, ref = getattr(p, k), PAPER_TABLE2[k]
        if k == "F_c":
            iv = f"{'':11}{'(PAM friction projected)':>28}"
        else:
            lo, hi = res.interval(k)
            sd = res.std[res.free.index({"m_a": "m2", "K_c": "k2", "D_c": "c2"}[k])]
            if k == "K_c":
                sd = sd * p.K_c**2  # dK = K^2 dk
            iv = f"{sd:11.3g}{f'[{lo:.6g}, {hi:.6g}]':>28}"
        t2 = f"{ref:16.5g}{100 * (v / ref - 1):+10.1f}%" if table2 else f"{'':27}"
        add(f"{k:6}{v:14.5g}{iv}{t2}  {UNITS[k]}")
    for k in ("m_b", "K_d", "D_d"):
        add(f"{k:6}{getattr(p, k):14.5g}{'':39}{'(fixed)':>16}{'':11}  {UNITS[k]}")
    add(f"{'F_ext':6}{ff.F_ext_N:14.5g}{'':39}{'(eq. 15)':>16}{'':11}  N")
    return "\n".join(out)


def frequency(cfg, ff: pipeline.FrequencyFit) -> str:
    """The report of a frequency-domain run."""
    out: list[str] = []
    add = out.append
    res, d = ff.fit, ff.data
    lo, hi = ff.band_hz
    if ff.source == "pam":
        add(f"PRM of {cfg.name} identified from the linearized PAM's receptance at the panhead "
            f"({lo:g}-{hi:g} Hz, {d.f_hz.size} frequencies)")
        add(frequency_prm_table(ff))
    else:
        add(f"{res.chain.n}-mass chain of {cfg.name} identified from the measured frequency "
            f"response ({d.source}: {d.n_points} frequencies, {lo:.4g}-{hi:.4g} Hz)")
        add(chain_table(ff))
    out += [f"FLAG {flag}" for flag in frequency_flags(ff)]  # plausibility: shown, exit 0
    modes = ", ".join(f"{v:.4g}" for v in res.chain.natural_frequencies())
    add(f"fit: rms {res.rms_magnitude_db:.3g} dB, {res.rms_phase_deg:.3g} deg over "
        f"{res.n_points} frequencies; solver {res.iterations} IPOPT iterations, "
        f"{res.wall_s:.2f} s; natural frequencies {modes} Hz")
    add(f"(*) Gauss-Newton, magnitude and phase residuals each with its own noise level "
        f"(s = {100 * res.sigma_magnitude:.3g} % of |H|, {math.degrees(res.sigma_phase_rad):.3g}"
        f" deg), Student's t {res.t95:.4g}.")
    if ff.source == "pam":
        add("    The data are the PAM's own linearization, which is a two-mass chain: the fit "
            "is exact to round-off\n    and so are its intervals. F_c does not act in a linear "
            "response: the PAM's joint friction projected onto M5.")
    else:
        add("    They hold when the chain can reproduce the data up to independent noise.")
    return "\n".join(out)


def _errors_rows(both: pipeline.BothDomains) -> list[tuple[str, str, str]]:
    rows = []
    t, f = both.time_errors, both.frequency_errors
    lo, hi = both.frequency.band_hz
    rows.append(("step response nrmse (of peak-to-peak)", f"{100 * t.nrmse:.3g} %",
                 f"{100 * f.nrmse:.3g} %"))
    rows.append(("step response rms", f"{1e3 * t.rms_m:.3g} mm", f"{1e3 * f.rms_m:.3g} mm"))
    for key, label, unit in (("rms_magnitude_error_dB", f"receptance rms magnitude error "
                              f"({lo:g}-{hi:g} Hz)", "dB"),
                             ("rms_phase_error_deg", "receptance rms phase error", "deg")):
        rows.append((label, f"{t.frequency[key]:.3g} {unit}", f"{f.frequency[key]:.3g} {unit}"))
    rows.append(("receptance largest magnitude error",
                 *(f"{e.frequency['max_magnitude_error_dB']:.3g} dB at "
                   f"{e.frequency['max_magnitude_error_at_Hz']:.4g} Hz" for e in (t, f))))
    return rows


def both_domains(cfg, both: pipeline.BothDomains) -> str:
    """identify.domain: both: the two PRMs side by side and their errors in both domains."""
    out: list[str] = []
    add = out.append
    run_, ff = both.time, both.frequency
    res, unc = run_.result, run_.validation.uncertainty
    lo, hi = ff.band_hz
    add(f"PRM of {cfg.name} identified from the PAM in both domains: the step response "
        f"(delta_Fy = {run_.references.damped.delta_Fy:g} N) and the receptance at the "
        f"panhead ({lo:g}-{hi:g} Hz)")
    table2 = cfg.paper_table2  # the column only for the paper's own pantograph
    add(f"{'':6}{'time domain':>14}{'95 % interval (*)':>26}{'frequency domain':>18}"
        f"{'95 % interval (**)':>26}{'paper Table 2' if table2 else '':>15}  unit")
    for i, k in enumerate(("m_a", "K_c", "D_c", "F_c")):
        lo_t, hi_t = unc.ci95[i]
        vf = getattr(ff.prm, k)
        ivf = ("(PAM friction projected)" if k == "F_c" else
               "[{:.6g}, {:.6g}]".format(*ff.fit.interval(k)))
        add(f"{k:6}{getattr(res.prm, k):14.5g}{f'[{lo_t:.6g}, {hi_t:.6g}]':>26}{vf:18.5g}"
            f"{ivf:>26}{f'{PAPER_TABLE2[k]:15.5g}' if table2 else '':>15}  {UNITS[k]}")
    for k in ("m_b", "K_d", "D_d"):
        add(f"{k:6}{getattr(res.prm, k):14.5g}{'(fixed)':>26}{getattr(ff.prm, k):18.5g}"
            f"{'(fixed)':>26}{'':15}  {UNITS[k]}")
    add(f"{'F_ext':6}{res.F_ext_N:14.5g}{'(eq. 15)':>26}{ff.F_ext_N:18.5g}{'(eq. 15)':>26}"
        f"{'':15}  N")
    add(f"{'errors against the PAM':44}{'time-domain PRM':>24}{'frequency-domain PRM':>26}")
    for label, a, b in _errors_rows(both):
        add(f"  {label:42}{a:>24}{b:>26}")
    add(f"(*) Gauss-Newton on the step residual, white-noise s = {1e3 * unc.sigma_m:.3f} mm; "
        f"(**) Gauss-Newton on the receptance residual.\n"
        "    Both data are the PAM's output, so the misfit is model error: the intervals say "
        "how tightly the data\n    pin each value down, not how far it is from the "
        "pantograph's.")
    return "\n".join(out)
