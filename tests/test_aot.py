"""The ahead-of-time build of the kernels (hwm_sim.core.aot): the same results as numba's JIT, to
the bit; ``hwm simulate`` without numba or scipy in the process; the cache's build, race and
failure rules; the JIT for whatever the build was not compiled for."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hwm_sim.core import aot, kernels
from hwm_sim.core.config import load_config
from hwm_sim.core.model import build_model

REPO = Path(__file__).resolve().parents[1]

# one offline run (2 s of the stock spin-up, sensors with noise) through hwm_sim.core.kernels,
# its every array saved; and which build served it
RUN = """
import sys
import numpy as np
from hwm_sim.core.config import load_config
from hwm_sim.core.pipeline import offline_run, profile_from_args
cfg = load_config()
r = offline_run(cfg, profile_from_args(cfg, 764.77), 2.0, seed=7)
t, rig = r.truth, r.rig
np.savez(sys.argv[1], rest=r.model.rest_state, rest_force=r.model.rest_force, pos=t.pos, quat=t.quat_xyzw, vel=t.vel,
         omega=t.omega, acc=t.acc, alpha=t.alpha, force=t.element_force, work=t.work["dampers"],
         lvdt=rig.lvdt, accel=rig.accel, angle=rig.drum_angle, speed=rig.drum_speed,
         loadcells=np.stack(list(rig.loadcell.values())), numba=np.array("numba" in sys.modules))
"""


@pytest.fixture(scope="module")
def built():
    """The module for this tree in the user's cache (built here if missing, as a first run would)."""
    try:
        return aot.build()
    except aot.AotUnavailable as exc:
        pytest.skip(f"no ahead-of-time build on this machine: {exc}")


def _run(tmp_path: Path, kind: str) -> dict:
    out = tmp_path / f"{kind}.npz"
    env = {**os.environ, aot.KERNELS_ENV: kind}
    subprocess.run([sys.executable, "-c", RUN, str(out)], check=True, env=env, cwd=REPO)
    with np.load(out) as data:
        return dict(data)


def test_the_ahead_of_time_build_gives_the_jit_results_to_the_bit(built, tmp_path):
    # bit-identical, not just close: neither build lets LLVM reassociate or fuse floating-point
    # operations (no fastmath), both call the same libm, so the same source gives the same bits
    compiled, jit = _run(tmp_path, "aot"), _run(tmp_path, "jit")
    assert not compiled.pop("numba") and jit.pop("numba")
    for name, values in jit.items():
        assert np.array_equal(compiled[name], values), name


def test_hwm_simulate_imports_neither_numba_nor_scipy(built, tmp_path):
    code = ("import sys, json; from hwm_sim.cli import main; rc = main(sys.argv[1:]); heavy = ('numba', 'scipy', "
            "'llvmlite'); print(json.dumps([rc, sorted(m for m in sys.modules if m.split('.')[0] in heavy)]))")
    proc = subprocess.run([sys.executable, "-c", code, "simulate", "--out", str(tmp_path / "bag"), "--duration", "1"],
                          check=True, capture_output=True, text=True, cwd=REPO)
    rc, heavy = json.loads(proc.stdout.splitlines()[-1])
    assert rc == 0 and heavy == []
    assert "JIT" not in proc.stderr


def test_arrays_the_build_was_not_compiled_for_go_to_the_jit(built):
    # an int32 kind array would be read as int64 by the compiled wrapper; the JIT compiles it
    model = build_model(load_config())
    args = model.kernel_args()
    results = []
    for kind in (args[3], args[3].astype(np.int32)):
        dy, fel, acc = np.zeros(model.rest_state.size), np.zeros((len(model.kind), 3)), np.zeros(6)
        kernels.derivatives(model.rest_state + 1e-3, 0.0, 10.0, 1.0, 0.5, *args[:3], kind, *args[4:], dy, fel, acc)
        results.append((dy, fel, acc))
    for a, b in zip(*results):
        assert np.array_equal(a, b)


def _isolated(monkeypatch, tmp_path):
    """A fresh cache and a process that has not decided on a build yet."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.delenv(aot.KERNELS_ENV, raising=False)
    monkeypatch.setattr(aot, "_loaded", [])


def _fake_compiler(monkeypatch, returncode=0, output="", during=None):
    """subprocess.run of the build replaced: writes a module file into the staging folder (or
    fails with ``output``); ``during`` runs while it "compiles" (another process's build)."""
    calls = []

    def run(cmd, env, **kwargs):
        calls.append(cmd)
        if during:
            during()
        if returncode == 0:
            (Path(cmd[-1]) / f"{aot.MODULE}{aot.SUFFIX}").write_bytes(b"built by " + cmd[-1].encode())
        return subprocess.CompletedProcess(cmd, returncode, "", output)

    monkeypatch.setattr(aot.subprocess, "run", run)
    return calls


def test_a_build_is_renamed_into_place_and_of_two_at_once_one_wins(monkeypatch, tmp_path):
    _isolated(monkeypatch, tmp_path)
    key = aot.build_key()
    other: list[Path] = []

    def another_process():
        # while this build "compiles", another process finishes the same build and renames it first
        if not other:
            other.append(Path())
            other[0] = aot.build(key, log=lambda m: None)

    _fake_compiler(monkeypatch, during=another_process)
    path = aot.build(key, log=lambda m: None)
    assert path == other[0] == aot.module_path(key)
    assert path.read_bytes().startswith(b"built by ")
    # nothing else in the cache: no staging folder, no scratch files
    assert sorted(p.name for p in aot.aot_dir().iterdir()) == [key]
    assert sorted(p.name for p in path.parent.iterdir()) == [path.name]


def test_a_failed_build_is_said_once_noted_and_not_retried_until_asked(monkeypatch, tmp_path, capsys):
    _isolated(monkeypatch, tmp_path)
    calls = _fake_compiler(monkeypatch, returncode=1, output="compiling...\nCompileError: command 'gcc' failed")
    assert aot.load() is None and aot.load() is None
    err = capsys.readouterr().err.splitlines()
    assert len([line for line in err if "JIT" in line]) == 1
    assert "CompileError: command 'gcc' failed" in err[-1]
    monkeypatch.setattr(aot, "_loaded", [])         # the next process
    assert aot.load() is None and len(calls) == 1   # the note stops it from building again
    assert "an earlier build failed: CompileError" in capsys.readouterr().err
    with pytest.raises(aot.AotUnavailable):         # hwm build-kernels tries again
        aot.retry_build(log=lambda m: None)
    assert len(calls) == 2


def test_a_cache_that_cannot_be_written_leaves_the_jit(monkeypatch, tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    _isolated(monkeypatch, blocker)
    calls = _fake_compiler(monkeypatch)
    assert aot.load() is None and calls == []
    assert "cannot write the kernel cache" in capsys.readouterr().err
