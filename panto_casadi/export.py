"""``python -m panto_casadi.export CONFIG``: the identified PRM and the PAM as generated C,
``.casadi`` files and a shared library (:mod:`panto_casadi.codegen.c_export`)."""

from __future__ import annotations

if __name__ == "__main__":  # python -m: the signal handlers first, then the heavy imports
    from .launch import launch

    launch("export")  # imports this module as panto_casadi.export, runs it and exits

from pathlib import Path

from . import config as config_mod
from . import outputs, pipeline
from .cli import Progress, default_out, entry_point, parser
from .codegen.c_export import DEFAULT_H, MAX_H, check_step
from .errors import InputError
from .models.chain import Chain
from .results import check_origin, read_chain

DESCRIPTION = """\
Export the identified two-mass PRM (eq. 12) and the articulated PAM of CONFIG for use outside
Python (controllers, observers, MPC). The PRM values are read from the result.json that
'python -m panto_casadi.identify CONFIG' wrote. Writes to DIR:
  c/prm.c, c/prm.h      prm_ode(x,u,p), prm_step(x,u,p,h), prm_linear(p): C needing only libm
  c/prm_params.h        the identified p as PRM_P[7] and the default step PRM_H [s]
  c/pam.c, c/pam.h      pam_ode(x,u), pam_coeffs(alpha1) (not for a config without 'pam')
  *.casadi              the same Functions for casadi.Function.load (Python, C++, MATLAB)
  libpanto_models.so    the C compiled with -O2 -fPIC -shared (when a C compiler is present)
  fmu/prm.fmu, pam.fmu  with --fmu: FMI 2.0 units (PRM: Co-Simulation and Model Exchange, PAM:
                        Co-Simulation) with their C sources and a linux64 binary
PRM: x = [y1, y2, y1', y2'] (m, m/s), u = [F_ext, F_y] (N),
     p = [m_a, K_c, D_c, F_c, m_b, K_d, D_d] (SI, compliances in m/N), h (s).
PAM: x = [alpha1, y, alpha1', y'] (rad, m, rad/s, m/s), u = [T_ext, F_y] (N m, N).
A result of a three-mass chain (fitted to a frequency response) has no PRM: then c/chain.c,
chain.h (chain_step(x,u,p,h), chain_transition, chain_advance, chain_affine), c/chain_params.h
(CHAIN_P, CHAIN_H), the .casadi files and the library are written instead (no --fmu).
Exit status: 0 ok, 2 bad input (missing result.json, bad config)."""


def main(argv=None) -> int:
    p = parser("python -m panto_casadi.export", DESCRIPTION)
    p.add_argument("--result", type=Path, default=None,
                   help="identify's result.json with the PRM values "
                        "(default: DIR/result.json)")
    p.add_argument("--step", type=float, default=DEFAULT_H,
                   help=f"default step PRM_H written to prm_params.h [s], at most {MAX_H:g} "
                        f"(default: {DEFAULT_H:g})")
    p.add_argument("--fmu", action="store_true",
                   help="also write DIR/fmu/prm.fmu and, for a config with 'pam', DIR/fmu/pam.fmu "
                        "(FMI 2.0, internal step at most --step; needs FMPy's FMI 2.0 headers)")
    args = p.parse_args(argv)
    check_step(args.step)
    log = Progress(args.quiet)
    cfg = config_mod.load(args.config)
    out = args.out or default_out(args.config, cfg.name)
    result = args.result or out / "result.json"
    if note := check_origin(result, cfg, given=args.result is not None):
        print(note)
    model = read_chain(result, args.config)  # before anything is written
    if isinstance(model, Chain) and args.fmu:
        raise InputError(f"--fmu: {result} holds a {model.n}-mass chain; the FMUs are built for "
                         "the two-mass PRM (export the chain's C without --fmu)")
    with outputs.RunFolder(out, "export", cfg.source, data=cfg.data_files()) as folder:
        staged = pipeline.export(cfg, model, folder.dir, fmu=args.fmu, h=args.step, log=log)
        published = folder.commit()
    what = (f"the {model.n}-mass chain of {result} of" if isinstance(model, Chain) else
            f"the PRM of {result}" + (" and the PAM" if cfg.pam is not None else "") + " of")
    print(f"exported {what} {cfg.name}: {len(published)} files in {out}")
    for name in published:
        print(f"  {out / name}")
    for note in staged.notes:
        print(f"note: {note}")
    return 0


cli = entry_point(main)
