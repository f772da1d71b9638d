"""Plausibility of a run, before and after the work: a model or a result that no engineer would
accept is refused (before) or flagged (after), never passed on in silence.

Before: the PAM's operating point must have the panhead above pivot 1 and the contact force
must stay positive through the step (:func:`check_operating_point`, an InputError).

After: an identified parameter whose 95 % interval contains zero (the record cannot identify
it; for a step response the interval robust to autocorrelated residuals), a frame mass or
compliance more than FRAME_FACTOR from the PAM's frame equivalent at M5, and a misfit above
the stated levels are flags: one line each, printed in the report and kept in result.json
under "flags". A run with flags still exits 0, with the flags shown.
"""

from __future__ import annotations

from .errors import InputError

#: Step-response misfit above which the PRM is flagged: rms over the reference's peak-to-peak
#: [-] (the DSA150 fits to 0.14 %).
MAX_NRMSE = 0.05
#: Frequency-response misfit above which a chain is flagged: rms magnitude error [dB] and rms
#: phase error [deg] over the band (the DSA380 receptance fits to well under both).
MAX_RMS_MAGNITUDE_DB = 3.0
MAX_RMS_PHASE_DEG = 15.0
#: Largest ratio between the identified m_a (K_c) and the PAM's vertical frame equivalent at
#: M5 (its mass, its compliance) before it is flagged [-]: the DSA150's are within 1.5x.
FRAME_FACTOR = 10.0


def check_operating_point(op, delta_Fy: float) -> None:
    """Refuse a PAM whose steady state has the panhead (M5) at or below pivot 1, or whose
    contact-force step ``delta_Fy`` [N] leaves a contact force <= 0 after the step."""
    if not op.y5 > 0:
        raise InputError(
            f"pam.geometry: at the operating point (alpha1 = {op.alpha1_deg:.3f} deg) the "
            f"panhead support M5 is {-op.y5:.3g} m below pivot 1; check pam.geometry.assembly "
            "and pam.geometry.lever_angle_deg")
    if op.contact_force + delta_Fy <= 0:
        raise InputError(
            f"step.delta_Fy: {delta_Fy:g} N on the static contact force {op.contact_force:.4g} "
            f"N leaves {op.contact_force + delta_Fy:.4g} N after the step: the panhead would "
            "leave the wire (the step must keep the contact force > 0)")


def interval_flags(intervals: dict[str, tuple[float, float]]) -> list[str]:
    """A flag for each parameter whose 95 % interval contains zero."""
    return [f"{name}: its 95 % interval [{lo:.3g}, {hi:.3g}] contains zero: the record "
            "cannot identify it (a record too short to show the decay, step.horizon, or a "
            "step too small beside the dry friction, step.delta_Fy?)"
            for name, (lo, hi) in intervals.items() if lo <= 0 <= hi]


def time_flags(prm, intervals: dict[str, tuple[float, float]], nrmse: float,
               op=None) -> list[str]:
    """Flags of a PRM identified from a step response (module docstring)."""
    flags = interval_flags(intervals)
    if nrmse > MAX_NRMSE:
        flags.append(f"fit: nrmse {100 * nrmse:.3g} % of the peak-to-peak, above "
                     f"{100 * MAX_NRMSE:g} %: the PRM does not reproduce the reference")
    if op is not None:
        for name, value, frame, unit in (("m_a", prm.m_a, op.mass_eq, "kg"),
                                         ("K_c", prm.K_c, 1.0 / op.stiffness_eq, "m/N")):
            ratio = value / frame
            if not 1 / FRAME_FACTOR <= ratio <= FRAME_FACTOR:
                flags.append(f"{name}: {value:.4g} {unit} is {ratio:.3g} times the PAM's "
                             f"frame equivalent at M5 ({frame:.4g} {unit})")
    return flags


def frequency_flags(intervals: dict[str, tuple[float, float]], rms_magnitude_db: float,
                    rms_phase_deg: float, masses=()) -> list[str]:
    """Flags of a chain fitted to a frequency response (module docstring)."""
    flags = interval_flags(intervals)
    if rms_magnitude_db > MAX_RMS_MAGNITUDE_DB or rms_phase_deg > MAX_RMS_PHASE_DEG:
        flags.append(f"fit: rms errors {rms_magnitude_db:.3g} dB and {rms_phase_deg:.3g} deg, "
                     f"above {MAX_RMS_MAGNITUDE_DB:g} dB or {MAX_RMS_PHASE_DEG:g} deg: the "
                     "chain does not reproduce the record (another order? "
                     "frequency_response.chain.order)")
    for i, m in enumerate(masses):
        if m < 1e-3:
            flags.append(f"m{i + 1}: {m:.3g} kg is not a pantograph mass (a receptance "
                         "declared as apparent_mass? frequency_response.quantity)")
    return flags
