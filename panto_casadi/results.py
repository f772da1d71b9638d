"""The identification's result.json: written by ``identify``, read by ``export`` (and any later
consumer of an identified PRM). One module owns the format in both directions.

Keys: status ("ok" | "failed"), config, reference ("pam" | "measurement"), message (failed
runs), stage1, prm (the seven parameters and F_ext_N), paper_table2, fit, uncertainty, frf,
solver, and chain (the PRM as the two-mass chain, see :func:`chain_json`). SI units throughout,
compliances in m/N.

A frequency-domain result (:func:`frequency_json`) has reference "frequency_response" or
"pam", domain "frequency", chain, prm for two masses, fit (rms magnitude and phase errors),
uncertainty (the chain's estimates), frf (the fitted chain's modes) and solver; with
``identify.domain: both`` the time-domain result carries it under "frequency", with both PRMs'
errors in both domains under "domains".
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from . import plausibility, reading
from .errors import InputError
from .models.chain import Chain
from .models.prm import PARAM_NAMES, PRMParams
from .pipeline import BothDomains, FrequencyFit, IdentifyRun

#: The paper's Table 2 (a DSA150 modelled by the PAM), reported beside the identified values
#: for comparison only.
PAPER_TABLE2 = {"m_a": 15.5, "K_c": 0.01, "D_c": 0.62, "F_c": 0.81}
#: Parameters that must be > 0 (masses, compliances); the others (dampers, friction) >= 0.
POSITIVE = ("m_a", "K_c", "m_b", "K_d")


def identify_json(run: IdentifyRun) -> dict:
    """The result.json mapping of an identify run (failed runs included)."""
    cfg, res = run.config, run.result
    out = {"status": res.status, "config": str(cfg.source) if cfg.source else None,
           "config_sha256": config_sha256(cfg), "reference": run.references.source}
    if res.message:
        out["message"] = res.message
    out["stage1"] = {k: res.stage1.get(k) for k in ("m_a", "K_c", "iterations", "wall_s",
                                                     "source")}
    if res.prm is not None:
        out["prm"] = {**dataclasses.asdict(res.prm), "F_ext_N": res.F_ext_N}
        if cfg.paper_table2:
            out["paper_table2"] = PAPER_TABLE2
    out["fit"] = res.fit
    if run.validation is not None:
        out["uncertainty"] = run.validation.uncertainty.to_json()
        if run.validation.frf is not None:
            out["frf"] = run.validation.frf.summary()
    out["solver"] = {k: res.solver.get(k) for k in ("iterations", "wall_s", "build_s", "steps")}
    if res.prm is not None:
        out["chain"] = chain_json(Chain.from_prm(res.prm))
    out["flags"] = time_flags(run)
    return out


def time_flags(run: IdentifyRun) -> list[str]:
    """Plausibility flags of a step-response identification (:mod:`.plausibility`): one line
    each, in result.json and the report."""
    res = run.result
    if res.prm is None or run.validation is None:
        return []
    unc = run.validation.uncertainty
    # The robust (Newey-West) interval: the white-noise one is 15-40x too narrow for the
    # smooth, autocorrelated misfit of a model reduction and would hide an unidentifiable D_c.
    ci = unc.ci95_hac if unc.ci95_hac is not None else unc.ci95
    intervals = {n: (float(ci[i, 0]), float(ci[i, 1])) for i, n in enumerate(unc.names)}
    pam = run.references.pam
    return plausibility.time_flags(res.prm, intervals, float(res.fit.get("nrmse", 0.0)),
                                   pam.op if pam is not None else None)


def frequency_flags(ff: FrequencyFit) -> list[str]:
    """Plausibility flags of a chain fitted to a frequency response."""
    res = ff.fit
    intervals = {n: res.interval(n) for n in res.free}
    return plausibility.frequency_flags(intervals, res.rms_magnitude_db, res.rms_phase_deg,
                                        masses=res.chain.m)


def chain_json(chain: Chain) -> dict:
    """The ``chain`` entry: masses, springs and dampers listed from the panhead down (element
    i joins mass i to mass i + 1, the last to the ground) and the lowest mass's dry friction;
    for the PRM masses [m_b, m_a], stiffness [1/K_d, 1/K_c], damping [D_d, D_c]."""
    return {"order": chain.n, "masses_kg": list(chain.m), "stiffness_N_per_m": list(chain.k),
            "damping_Ns_per_m": list(chain.c), "dry_friction_N": chain.F_c}


def frequency_json(ff: FrequencyFit, cfg=None) -> dict:
    """The result.json mapping of a chain identified from a receptance (module docstring)."""
    res = ff.fit
    out = {"status": "ok" if res.success else "failed"}
    if cfg is not None:
        out["config"] = str(cfg.source) if cfg.source else None
        out["config_sha256"] = config_sha256(cfg)
    out.update(reference=ff.source, domain="frequency", chain=chain_json(res.chain))
    if not res.success:
        out["message"] = f"frequency fit: IPOPT returned {res.status}"
    if ff.prm is not None:
        out["prm"] = {**dataclasses.asdict(ff.prm), "F_ext_N": ff.F_ext_N}
        if ff.source == "pam" and (cfg is None or cfg.paper_table2):
            out["paper_table2"] = PAPER_TABLE2
    j = res.to_json()
    out["fit"] = {**j["fit"], "band_Hz": list(ff.band_hz), "data": ff.data.source}
    out["uncertainty"] = {"method": "Gauss-Newton, magnitude and phase residuals each with "
                                    "its own noise level", "t95": res.t95,
                          "estimates": j["estimates"], "fixed": j["fixed"],
                          "correlation": j["correlation"],
                          "friction": ff.friction_source}
    chain = res.chain
    out["frf"] = {"band_Hz": list(ff.band_hz),
                  "output": "panhead displacement per unit downward contact force [m/N]",
                  "natural_frequencies_Hz": [float(v) for v in chain.natural_frequencies()],
                  "static_receptance_m_per_N": chain.static_compliance()}
    out["solver"] = {"iterations": res.iterations, "wall_s": res.wall_s, "status": res.status}
    out["flags"] = frequency_flags(ff)
    return out


def both_json(both: BothDomains) -> dict:
    """identify.domain: both: the time-domain result (its keys as for a time run, so export
    takes that PRM) with the frequency-domain one under "frequency" and both PRMs' errors in
    both domains under "domains"."""
    out = identify_json(both.time)
    out["domain"] = "both"
    out["frequency"] = frequency_json(both.frequency)
    out["domains"] = {"time_prm": both.time_errors.to_json(),
                      "frequency_prm": both.frequency_errors.to_json()}
    return out


def config_sha256(cfg) -> str | None:
    """SHA-256 of a config file and the data files it names (the manifest's config_sha256)."""
    return reading.sha256_of([cfg.source, *cfg.data_files()]) if cfg.source else None


def _origin(path: Path, result: dict) -> str | None:
    """The config SHA-256 a result was identified from: its own record, else the manifest
    beside it (older results), else None."""
    sha = result.get("config_sha256")
    if isinstance(sha, str):
        return sha
    manifest = path.parent / "manifest.json"  # outputs.MANIFEST, the folder's record
    if not manifest.exists():
        return None
    try:
        data = reading.read_json(manifest)
        sha = data["runs"]["identify"]["config_sha256"]
    except (InputError, KeyError, TypeError):
        return None
    return sha if isinstance(sha, str) else None


def check_origin(path: Path, cfg, given: bool) -> str | None:
    """Compare the config a result.json was identified from with ``cfg``. The default
    DIR/result.json of another config (another SHA-256) is refused with one line naming both;
    one given on purpose (``given``: --result) is used, and the note returned says so (the
    command prints it in its report). None when they match or the origin is unknown."""
    path = Path(path)
    mine = config_sha256(cfg)
    try:
        result = reading.read_json(path) if path.exists() else None
    except InputError:
        return None  # read_prm / read_chain say what is wrong with it
    if not isinstance(result, dict) or mine is None:
        return None
    theirs = _origin(path, result)
    if theirs is None or theirs == mine:
        return None
    named = result.get("config")
    named = named if isinstance(named, str) and len(named) <= 120 else reading.short(named, 80)
    if not given:
        raise InputError(f"{path}: identified from another config ({named}, SHA-256 "
                         f"{theirs[:12]}), not {cfg.source} ({mine[:12]}); run identify on "
                         f"{cfg.source} first, or give --result {path} on purpose")
    return (f"note: {path} was identified from another config ({named}, SHA-256 "
            f"{theirs[:12]}), used as given by --result with {cfg.source} ({mine[:12]})")


def read_prm(path: Path, config_path: Path | str = "CONFIG") -> PRMParams:
    """PRM parameters from an identify result.json, checked: numbers (not booleans), finite,
    masses and compliances > 0, dampers and friction >= 0. InputError names the file and key."""
    path = Path(path)
    if not path.exists():
        failure = path.parent / "failure.json"
        hint = (f" (the last identify run failed, see {failure})" if failure.is_file()
                else "")
        raise InputError(f"{path}: no identification result{hint}; run "
                         f"'python -m panto_casadi.identify {config_path}' first "
                         "(or pass --result)")
    result = reading.read_json(path)
    if isinstance(result, dict) and result.get("status") == "failed":
        # the solver's own words, on one line and cut (a hostile file may hold anything)
        why = " ".join(str(result.get("message", "?")).split())[:200]
        raise InputError(f"{path}: the identification failed ({why}); nothing to export")
    prm = result.get("prm") if isinstance(result, dict) else None
    if not isinstance(prm, dict):
        raise InputError(f"{path}: not an identify result with a 'prm' section")
    values = {}
    for k in PARAM_NAMES:
        values[k] = _check_number(path, f"prm.{k}", prm.get(k), k in POSITIVE)
    return PRMParams(**values)


def read_chain(path: Path, config_path: Path | str = "CONFIG") -> PRMParams | Chain:
    """The identified model of a result.json: its PRM when it has one (:func:`read_prm`),
    else its chain (a three-mass fit), checked like the PRM: masses and stiffnesses > 0,
    dampers and friction >= 0."""
    path = Path(path)
    try:
        result = reading.read_json(path) if path.exists() else None
    except InputError:
        result = None  # read_prm says what is wrong with it
    if not (isinstance(result, dict) and "prm" not in result
            and result.get("status") != "failed" and isinstance(result.get("chain"), dict)):
        return read_prm(path, config_path)
    chain = result["chain"]
    order = chain.get("order")
    if order not in (2, 3) or isinstance(order, bool):
        raise InputError(f"{path}: chain.order: must be 2 or 3, got {order!r}")
    values = {}
    for key, positive in (("masses_kg", True), ("stiffness_N_per_m", True),
                          ("damping_Ns_per_m", False)):
        v = chain.get(key)
        if not isinstance(v, list) or len(v) != order:
            raise InputError(f"{path}: chain.{key}: must be a list of {order} numbers, got {v!r}")
        values[key] = [_check_number(path, f"chain.{key}[{i}]", x, positive)
                       for i, x in enumerate(v)]
    F_c = _check_number(path, "chain.dry_friction_N", chain.get("dry_friction_N", 0.0), False)
    return Chain(m=values["masses_kg"], k=values["stiffness_N_per_m"],
                 c=values["damping_Ns_per_m"], F_c=F_c)


def _check_number(path: Path, key: str, v, positive: bool) -> float:
    """``v`` as a float, checked: a number (not a boolean) within the float range, finite, > 0
    (``positive``) or >= 0; else InputError naming the file and key."""
    x = reading.real(v, f"{path}: {key}")
    if positive and not x > 0:
        raise InputError(f"{path}: {key}: must be > 0, got {x!r}")
    if not positive and x < 0:
        raise InputError(f"{path}: {key}: must be >= 0, got {x!r}")
    return x
