"""Limits of a controller design, checked before any work: the sampling period against the
PRM's fastest mode, and the transport delay's buffer (one state of the controller and of the
loop per delayed sample) against a size the design's dense matrices can hold.

Measured without them: ``--period 1`` ended in a LinAlgError (the panhead mode aliased far
beyond Nyquist), ``--delay 100`` asked for a 74 GiB loop matrix.
"""

from __future__ import annotations

from ..errors import InputError
from ..models.chain import Chain
from ..models.prm import PRMParams

#: Fewest samples per period of the PRM's fastest natural frequency [-]: below Nyquist's 2
#: the controller cannot see the mode it damps; 4 leaves room for the lag and the delay.
MIN_SAMPLES_PER_MODE = 4.0
#: Most delayed samples: each one is a state of the controller's command buffer and of the
#: closed loop [-] (the default 5 ms at 1 kHz is 5).
MAX_DELAY_SAMPLES = 200


def check_timing(prm: PRMParams | Chain, delay_s: float, period_s: float) -> None:
    """InputError naming --period or --delay when the design cannot be built or be right
    (for the PRM or a chain)."""
    chain = prm if isinstance(prm, Chain) else Chain.from_prm(prm)
    f_max = float(chain.natural_frequencies()[-1])
    if period_s * f_max * MIN_SAMPLES_PER_MODE > 1.0:
        raise InputError(
            f"--period: {period_s:g} s samples the PRM's fastest mode ({f_max:.3g} Hz) fewer "
            f"than {MIN_SAMPLES_PER_MODE:g} times per period: at most "
            f"{1 / (MIN_SAMPLES_PER_MODE * f_max):.3g} s (a period in ms instead of s?)")
    n = delay_s / period_s
    if n > MAX_DELAY_SAMPLES:
        raise InputError(
            f"--delay: {delay_s:g} s is {n:,.0f} control periods of {period_s:g} s, more than "
            f"{MAX_DELAY_SAMPLES} (each delayed sample is a state of the controller): a delay "
            "in ms instead of s?")
