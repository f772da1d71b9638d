"""Limits of a controller design, checked before any work: the sampling period against the
PRM's fastest mode, the transport delay's buffer (one state of the controller and of the
loop per delayed sample) against a size the design's dense matrices can hold, and the
actuator's lag against the PRM's slowest mode.

Measured without them: ``--period 1`` ended in a LinAlgError (the panhead mode aliased far
beyond Nyquist), ``--delay 100`` asked for a 74 GiB loop matrix, ``--lag 1e6`` (dsa150 at
1 kHz) in a LinAlgError of the Riccati solver (the lag's input gain 1 - exp(-Ts / lag), 1e-9,
left the force all but uncontrollable).
"""

from __future__ import annotations

import math

from ..errors import InputError
from ..models.chain import Chain
from ..models.prm import PRMParams

#: Fewest samples per period of the PRM's fastest natural frequency [-]: below Nyquist's 2
#: the controller cannot see the mode it damps; 4 leaves room for the lag and the delay.
MIN_SAMPLES_PER_MODE = 4.0
#: Most delayed samples: each one is a state of the controller's command buffer and of the
#: closed loop [-] (the default 5 ms at 1 kHz is 5).
MAX_DELAY_SAMPLES = 200
#: Most decades the lag's corner frequency 1 / (2 pi lag) may lie below the PRM's slowest
#: natural frequency [-]. A decade below it the force reaches every mode of the PRM 20 dB down
#: and nearly a quarter-period late: a longer lag leaves the controller nothing to act on (the
#: design's loop then sits at a spectral radius of 1.000000, measured from 1e4 s on the dsa150),
#: and long before the input gain 1 - exp(-Ts / lag) vanishes in rounding it is a lag typed in
#: ms instead of s (20 for 20 ms is 20 s; the dsa150's limit is 5.2 s).
MAX_LAG_DECADES = 1.0


def check_timing(prm: PRMParams | Chain, delay_s: float, period_s: float,
                 lag_s: float = 0.0) -> None:
    """InputError naming --period, --delay or --lag when the design cannot be built or be
    right (for the PRM or a chain)."""
    chain = prm if isinstance(prm, Chain) else Chain.from_prm(prm)
    freqs = chain.natural_frequencies()
    f_max = float(freqs[-1])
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
    f_min = float(freqs[0])
    lag_max = 10.0 ** MAX_LAG_DECADES / (2 * math.pi * f_min) if f_min > 0 else math.inf
    if lag_s > lag_max:
        raise InputError(
            f"--lag: {lag_s:g} s puts the actuator's corner frequency "
            f"({1 / (2 * math.pi * lag_s):.3g} Hz) more than {MAX_LAG_DECADES:g} decade below "
            f"the PRM's slowest mode ({f_min:.3g} Hz), where it reaches no mode: at most "
            f"{lag_max:.3g} s (a lag in ms instead of s?)")
