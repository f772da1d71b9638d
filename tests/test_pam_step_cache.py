"""The compiled PAM step loaded by the key of its inputs (simulation.pam_forces.compiled_step,
compiled.keyed_function): a warm run does not build the symbolic step; a change of a config
number, of a step option or of the source builds it again; the library's SHA-256 check stays;
the loaded step gives the same trajectories, bit for bit, as the freshly built one."""

import dataclasses
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT

from panto_casadi import compiled
from panto_casadi.models import steady
from panto_casadi.models.pam import build, fingerprint
from panto_casadi.simulation import pam_forces, pam_step
from panto_casadi.simulation.friction import build_simulator

pytestmark = pytest.mark.skipif(compiled.compiler() is None, reason="needs a C compiler")


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """One cold cache for the module (the step compiled once, and once per changed input)."""
    mp = pytest.MonkeyPatch()
    d = tmp_path_factory.mktemp("cache")
    d.chmod(0o700)
    mp.setenv("PANTO_CASADI_CACHE", str(d))
    yield d
    mp.undo()


@pytest.fixture
def builds(cache, monkeypatch):
    """The number of symbolic builds of the step (calls of pam_forces.pam_step)."""
    count = [0]
    real = pam_forces.pam_step

    def counted(*a, **k):
        count[0] += 1
        return real(*a, **k)

    monkeypatch.setattr(pam_forces, "pam_step", counted)
    return count


def _simulate(model, horizon=1.0, jit=True):
    op = steady.solve(model)
    r = pam_step.simulate(model, op, -20.0, horizon, 1e-3, jit=jit)
    return np.vstack([r.alpha1, r.y, r.y5, r.alpha1_dot, r.y_dot])


def test_warm_run_loads_without_building_and_matches_bit_for_bit(dsa150, builds):
    cold = _simulate(build(dsa150.pam))  # a new model: its own simulators
    assert builds[0] == 1
    warm = _simulate(build(dsa150.pam))
    assert builds[0] == 1  # loaded by its key, not built
    assert np.array_equal(cold, warm)
    # And against CasADi's virtual machine, which shares no compiled code with either.
    vm = _simulate(build(dsa150.pam), jit=False)
    assert np.max(np.abs(vm - warm)) < 1e-12 * max(1.0, np.max(np.abs(vm)))


def test_a_changed_config_number_builds_again(dsa150, builds):
    pam_forces.compiled_step(build(dsa150.pam))
    n = builds[0]
    j = dsa150.pam.joints
    changed = dataclasses.replace(
        dsa150.pam, joints=dataclasses.replace(
            j, joint1=dataclasses.replace(j.joint1, dry=j.joint1.dry * (1 + 1e-6))))
    step = pam_forces.compiled_step(build(changed))
    assert builds[0] == n + 1
    pam_forces.compiled_step(build(changed))
    assert builds[0] == n + 1  # and that one is found the next time
    # The changed number is in the code: the two steps differ.
    args = dict(q=[0.6, 0.0], v=[0.01, 0.0], phi=[0, 0], u=[100.0, 1.0], h=1e-3)
    base = pam_forces.compiled_step(build(dsa150.pam))
    assert base(**args)["v_next"][0] != step(**args)["v_next"][0]


def test_a_changed_step_option_builds_again(dsa150, builds):
    model = build(dsa150.pam)
    pam_forces.compiled_step(model)
    n = builds[0]
    pam_forces.compiled_step(model, n_iter=12)
    assert builds[0] == n + 1
    pam_forces.compiled_step(model, n_iter=12)
    pam_forces.compiled_step(model)
    assert builds[0] == n + 1


def test_a_changed_source_builds_again(dsa150, builds, monkeypatch):
    model = build(dsa150.pam)
    pam_forces.compiled_step(model)
    n = builds[0]
    digest = pam_forces.step_sources_digest()
    monkeypatch.setattr(pam_forces, "step_sources_digest", lambda: "0" + digest[1:])
    pam_forces.compiled_step(model)
    assert builds[0] == n + 1


def test_the_source_digest_follows_every_byte(tmp_path):
    a, b = tmp_path / "a.py", tmp_path / "b.py"
    a.write_text("x = 1.0\n")
    b.write_text("y = 2\n")
    d = pam_forces.sources_digest((a, b))
    b.write_text("y = 3\n")
    assert pam_forces.sources_digest((a, b)) != d
    b.write_text("y = 2\n")
    assert pam_forces.sources_digest((a, b)) == d


@pytest.mark.parametrize(("module", "declared"), [
    ("panto_casadi.simulation.pam_forces", "STEP_SOURCES"),
    ("panto_casadi.simulation.pam_step", "CHUNK_SOURCES")])
def test_the_sources_are_every_module_the_builder_imports(module, declared):
    code = (f"import sys, {module} as f; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'panto_casadi')); "
            f"print(sorted(f.{declared}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, check=True).stdout.splitlines()
    imported, listed = eval(out[0]), eval(out[1])
    assert set(imported) == set(listed), set(imported) ^ set(listed)


@pytest.mark.parametrize("n_steps", [1234, 2 * pam_step.CHUNK])
def test_the_compiled_chunks_are_the_single_steps_bit_for_bit(dsa150, cache, n_steps):
    model = build(dsa150.pam)
    op = steady.solve(model)
    chunks = pam_step._simulator(model, n_steps, jit=True)
    single = build_simulator(pam_forces.compiled_step(model), n_steps)
    args = dict(q0=[op.alpha1, op.y], v0=[0, 0], phi0=[0, 0], u=[op.contact_force - 20, 1.0],
                h=1e-3)
    a, b = chunks(**args), single(**args)
    for k in ("Q", "V", "PHI", "RES"):
        assert a[k].shape == (b[k].shape[0], n_steps)
        assert np.array_equal(a[k].full(), b[k].full()), k


def test_a_changed_chunk_source_builds_again(dsa150, builds, monkeypatch):
    model = build(dsa150.pam)
    pam_step.chunk(model)
    n = builds[0]
    pam_step.chunk(build(dsa150.pam))
    assert builds[0] == n
    real = pam_forces.modules_digest
    monkeypatch.setattr(pam_forces, "modules_digest",
                        lambda m: real(m) if m != pam_step.CHUNK_SOURCES else "changed")
    pam_step.chunk(model)
    assert builds[0] == n + 1


def test_a_model_not_made_by_build_is_always_built(dsa150, builds):
    model = dataclasses.replace(build(dsa150.pam))
    assert fingerprint(model) is None
    pam_forces.compiled_step(model)
    pam_forces.compiled_step(model)
    assert builds[0] == 2


def test_a_bad_index_or_library_is_never_loaded(dsa150, builds, cache):
    for old in cache.glob("pam_step_inputs_*.txt"):
        old.unlink()
    model = build(dsa150.pam)
    pam_forces.compiled_step(model)
    assert builds[0] == 1  # no index: built (and its library found by the code's hash)
    (index,) = cache.glob("pam_step_inputs_*.txt")  # only the step's, not the chunk's
    lib = cache / index.read_text().strip()
    n = builds[0]
    index.write_text("../pam_step_" + "0" * 24 + ".so\n")  # outside the cache: refused
    pam_forces.compiled_step(model)
    assert builds[0] == n + 1 and index.read_text().strip() == lib.name
    lib.write_bytes(lib.read_bytes() + b"\0")  # damaged: its SHA-256 no longer matches
    pam_forces.compiled_step(model)
    assert builds[0] == n + 2
    assert compiled.verified(lib)  # compiled again, with its record


def test_the_responses_y5_is_the_models_position(dsa150):
    model = build(dsa150.pam)
    a = np.linspace(0.55, 0.7, 301)
    y = np.linspace(-0.01, 0.01, 301)
    want = [float(model.positions(alpha1=ai, y=yi)["y5"]) for ai, yi in zip(a, y)]
    got = pam_step._height(model).map(a.size)(a, y).full().ravel()
    assert np.array_equal(got, want)
