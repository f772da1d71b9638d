"""`python -m panto_casadi.<command>` hands itself to panto_casadi.launch before its heavy
imports: a signal that arrives while CasADi loads ends in one line and 130/143, like the
console scripts (tests/test_hostile.py), never in a KeyboardInterrupt traceback.

The signal is sent deterministically: a sitecustomize module (run by the interpreter at start)
wraps the import machinery and signals the process itself when `casadi` is first imported."""

import os
import subprocess
import sys

import pytest
from conftest import DSA150, ROOT

SITECUSTOMIZE = """
import builtins, os, signal
_real = builtins.__import__
def _import(name, *args, **kwargs):
    if name == "casadi" and not getattr(_import, "sent", False):
        _import.sent = True
        os.kill(os.getpid(), signal.{sig})
    return _real(name, *args, **kwargs)
builtins.__import__ = _import
"""


@pytest.mark.parametrize("command", ["identify", "pam"])
@pytest.mark.parametrize("sig,status", [("SIGINT", 130), ("SIGTERM", 143)])
def test_a_signal_while_casadi_loads_under_python_m(tmp_path, command, sig, status):
    (tmp_path / "sitecustomize.py").write_text(SITECUSTOMIZE.format(sig=sig))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), str(ROOT)])}
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", f"panto_casadi.{command}", str(DSA150),
                        "--out", str(out)], capture_output=True, text=True, env=env,
                       cwd=ROOT, timeout=120)
    assert p.returncode == status, p.stderr
    assert p.stderr.strip() == f"interrupted ({sig})"
    assert not out.exists() or not any(out.iterdir())  # nothing half-written


# A pool worker's start-up (the interpreter and its imports, before its loop can ignore
# SIGINT) is where a Ctrl-C, which reaches the whole process group, used to print the worker's
# KeyboardInterrupt traceback. Here each worker signals its own group from its sitecustomize,
# i.e. in the middle of that start-up, deterministically.
WORKER_SITECUSTOMIZE = """
import os, signal, sys
if any("spawn_main" in a for a in getattr(sys, "orig_argv", ())):
    os.killpg(os.getpgid(0), signal.SIGINT)
"""

POOL_DRIVER = """
import sys, time
from panto_casadi import pool

def task(x):
    time.sleep(5)
    return x

if __name__ == "__main__":
    try:
        print(list(pool.imap_unordered(task, [(i,) for i in range(4)], 2)))
    except KeyboardInterrupt:
        print("parent: interrupted", file=sys.stderr)
        sys.exit(130)
"""


def test_ctrl_c_during_the_pool_workers_start_up_prints_no_worker_traceback(tmp_path):
    (tmp_path / "sitecustomize.py").write_text(WORKER_SITECUSTOMIZE)
    (tmp_path / "driver.py").write_text(POOL_DRIVER)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), str(ROOT)])}
    p = subprocess.run([sys.executable, str(tmp_path / "driver.py")], capture_output=True,
                       text=True, env=env, cwd=tmp_path, timeout=60, start_new_session=True)
    assert p.returncode == 130, p.stderr
    assert p.stderr.strip() == "parent: interrupted"  # the parent's line, nothing from a worker


def test_a_closed_stdout_ends_quietly_with_141(tmp_path):
    # `python -m panto_casadi.pam CONFIG | head -1`: the reader goes before the report is
    # printed; the command ends as a SIGPIPE would end a C program (141, no message), not in
    # "error: internal error, BrokenPipeError" and 3. The read end is closed before the child
    # has even imported, so every write of the report meets a broken pipe.
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", "panto_casadi.pam", str(DSA150), "--out",
                          str(out), "--quiet"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, env=env, cwd=ROOT)
    p.stdout.close()
    _, err = p.communicate(timeout=120)
    assert p.returncode == 141, err
    assert err.decode().strip() == ""
    assert (out / "pam.json").is_file()  # the set was published before the report
