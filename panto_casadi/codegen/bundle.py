"""One export of an identified model, whoever asks for it (``identify --export``, ``export``,
``control``): generated C, ``.casadi`` files, the shared library and, on request, the FMUs.

It takes the built :class:`~panto_casadi.models.steady.PAMSetup` (model and steady state),
never a config: the PAM is built and solved once per run, by the caller's pipeline, whatever
is exported from it.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from ..errors import InputError
from ..models.chain import Chain
from ..models.prm import PRMParams
from ..models.steady import PAMSetup
from . import c_export, chain_export
from . import fmu as fmu_units
from .c_export import DEFAULT_H, Exported


def export(setup: PAMSetup | None, model: PRMParams | Chain, out: Path, *, fmu: bool = False,
           h: float = DEFAULT_H, name: str = "", static_force: float | None = None,
           stop_time: float = 20.0, log: Callable[[str], None] = lambda m: None) -> Exported:
    """Write the export of ``model`` into ``out`` and return the written paths (and notes).

    ``model``: the identified PRM (c/prm.*, c/prm_params.h, and with ``setup`` the PAM's
    c/pam.*; the .casadi files; libpanto_models.so), or a lumped chain fitted to a frequency
    response (c/chain.*; no FMU). ``fmu``: also out/fmu/prm.fmu and, with ``setup``,
    out/fmu/pam.fmu. ``h`` [s]: the default step PRM_H and the FMUs' largest internal step.
    ``name``: the pantograph's name in the PAM's headers and FMU. ``static_force`` [N]: the
    static contact force the PRM's FMU starts under (default: the PAM's, ``setup.op``);
    ``stop_time`` [s]: the FMUs' default experiment.

    A missing C compiler leaves the libraries out (said in ``notes``); the C sources are the
    product here, a compiler can be brought to them.
    """
    c_export.check_step(h, "h")
    if isinstance(model, Chain):
        if fmu:
            raise InputError(f"--fmu: a {model.n}-mass chain; the FMUs are built for the "
                             "two-mass PRM (export the chain's C without --fmu)")
        return chain_export.export_chain(model, out, log=log, h=h)
    if fmu:  # checked before anything is written
        fmu_units.fmi_headers()
        if setup is None and static_force is None:
            raise InputError(fmu_units.NO_STATIC_FORCE)
    written = c_export.export_all(setup, model, out, name=name, log=log, h=h)
    if fmu:
        fmus = fmu_units.export_fmus(setup, model, out, name=name, static_force=static_force,
                                     stop_time=stop_time, h_max=h, log=log)
        written.extend(fmus)
        written.notes.extend(fmus.notes)
    return written

