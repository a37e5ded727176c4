"""The compiled 3-DOF level phase (codegen/serial_generate.py, codegen/c/hexopt_serial.c,
hexopt/compiled/serial_runtime.py) against the Python path: the same joints as IPOPT's
(serial_nlp.solve_serial) on random slopes within the envelope, the same verdict beyond it,
the six legs' closed form in C against the checked NumPy one, and the manifest's refusals."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest

import hexopt
from conftest import ROOT, one_error_line
from hexopt.bench.serial_cases import BEYOND, slope_cases
from hexopt.codegen.manifest import stale_reasons
from hexopt.compiled import serial_abi as abi
from hexopt.compiled import serial_runtime as sr
from hexopt.errors import RuntimeLibraryError, SolverError
from hexopt.levelling import serial_problem as sp
from hexopt.levelling.serial_closed_form import closed_form_pose
from hexopt.levelling.serial_nlp import solve_serial
from hexopt.robot import serial_leg as sl

#: Joints of the C and of IPOPT where both reach the same local maximum, rad.
JOINT_TOL = 1e-6


@pytest.fixture(scope="module")
def built(freenove_build):
    model, out = freenove_build
    return model, sr.load(model, out)


def feet_of(model, joints) -> np.ndarray:
    return np.array([sl.foot_position(model.leg(n), q) for n, q in zip(model.leg_names, joints)])


def test_the_build_is_current_and_stamped(freenove_build):
    model, out = freenove_build
    assert stale_reasons(out, model) == []
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["problem"] == abi.PROBLEM and manifest["model"]["sha256"] == model.sha256
    assert list(manifest["functions"]) == list(abi.FUNCTIONS)


def test_within_the_envelope_the_c_levels_with_ipopts_joints(built):
    model, solver = built
    cases = slope_cases(model, 30, seed=7301)
    levelled = same = 0
    for joints, up in cases:
        out = solver.solve(sp.make_problem(model, joints, up).parameters(0.0, 1.0))
        ref = solve_serial(model, joints, up)
        assert ref.reachable
        r = sr.solve_serial_compiled(model, joints, up, build_dir=solver.build_dir)
        assert r.status == "levelled"  # the C's answer, or IPOPT's where the C did not level
        if not out.levelled:
            assert out.status in (abi.ERR_KKT, abi.NOT_STARTED) and r.method == "ipopt"
            continue
        levelled += 1
        assert r.method == "compiled" and r.residual_tilt < sp.REACHABLE_TOL
        # the feet stay where they stood, by forward kinematics and the returned pose
        moved = feet_of(model, r.joints) @ r.body_rotation.T + r.body_position
        assert np.abs(moved - feet_of(model, joints)).max() < 1e-8
        if np.abs(r.joints - ref.joints).max() <= JOINT_TOL:
            same += 1
        else:  # another local maximum of the max-min: a level pose, never a better one than IPOPT's
            assert r.min_margin < ref.min_margin
    assert levelled >= 0.9 * len(cases) and same >= 0.9 * levelled, (levelled, same)


def test_beyond_the_envelope_both_say_not_levelled(built):
    model, solver = built
    for joints, up in slope_cases(model, 6, seed=7302, inclinations=BEYOND):
        out = solver.solve(sp.make_problem(model, joints, up).parameters(0.0, 1.0))
        ref = solve_serial(model, joints, up)
        assert not out.levelled and not ref.reachable
        with pytest.raises(SolverError, match="fallback='ipopt'"):
            sr.solve_serial_compiled(model, joints, up, fallback=None, build_dir=solver.build_dir)
        assert sr.solve_serial_compiled(model, joints, up, build_dir=solver.build_dir).status == "beyond reach"


def test_the_closed_form_in_c_is_the_python_one(built):
    model, solver = built
    cases = slope_cases(model, 60, seed=7303, inclinations=(0.0, np.radians(35.0)))
    verdicts = set()
    for joints, up in cases:
        problem = sp.make_problem(model, joints, up)
        ref = closed_form_pose(model, problem)
        out = solver.closed_form(problem.parameters(0.0, 1.0))
        verdicts.add(ref.feasible)
        assert (out.status == abi.OK) == ref.feasible
        if ref.feasible:
            np.testing.assert_allclose(out.x, ref.decision(), rtol=0, atol=1e-12)
    assert verdicts == {True, False}  # both kinds were tried


def test_the_manifest_refuses_a_build_of_another_model(built, model, tmp_path):
    freenove, solver = built
    copy = tmp_path / "freenove"
    shutil.copytree(solver.build_dir, copy, ignore=shutil.ignore_patterns("obj", "armhf"))
    with pytest.raises(RuntimeLibraryError, match="different model file"):
        sr.load(model, copy)
    manifest = json.loads((copy / "manifest.json").read_text())
    manifest.pop("problem")
    (copy / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(RuntimeLibraryError, match="not a build of the 3-DOF"):
        sr.load(freenove, copy)


def test_the_header_states_the_abi():
    text = (ROOT / "codegen" / "c" / "hexopt_serial.h").read_text()
    macros = {k: int(v) for k, v in re.findall(r"#define HEXOPT_SERIAL_(\w+) \(?(-?\d+)\)?", text)}
    assert macros["N_P"] == sp.N_P == abi.N_P and macros["N_X"] == sp.N_X == abi.N_X
    assert (macros["P_UP"], macros["P_TARGET"]) == (sp.P_UP.start, sp.P_TARGET.start)
    assert (macros["P_TILT_WEIGHT"], macros["P_MARGIN_WEIGHT"]) == (sp.P_TILT_WEIGHT, sp.P_MARGIN_WEIGHT)
    assert (macros["X_T"], macros["X_W"], macros["X_S"]) == (sp.X_T.start, sp.X_W.start, sp.X_S)
    assert macros["N_INFO"] == abi.N_INFO
    for name, code in [("OK", abi.OK), ("ERR_KKT", abi.ERR_KKT), ("NOT_STARTED", abi.NOT_STARTED)]:
        assert macros[name] == code


def test_single_precision_is_refused_with_one_line(tmp_path):
    r = subprocess.run([sys.executable, "-m", "hexopt.codegen", "models/freenove_big_hexapod.toml", "-o",
                        str(tmp_path / "b"), "--precision", "single"], capture_output=True, text=True,
                       cwd=ROOT, timeout=120)
    one_error_line(r, "double precision only")
    assert not (tmp_path / "b").exists()


def test_the_reduced_level_phase_is_the_full_one_with_the_joints_eliminated(freenove_build):
    """At body positions around the closed form, the reduced NLP's constraints and objective
    are the full NLP's at the expanded decision vector, whose feet stay where they stood."""
    import casadi as ca

    from hexopt.levelling.serial_nlp import reduced_level_nlp, serial_levelling_nlp

    model = freenove_build[0]
    reduced, full = reduced_level_nlp(model), serial_levelling_nlp(model)
    f_red = ca.Function("r", [reduced.x, reduced.p], [reduced.f, reduced.g, reduced.full, reduced.feet])
    f_full = ca.Function("f", [full.x, full.p], [full.f, full.g])
    rng = np.random.default_rng(7304)
    for joints, up in slope_cases(model, 5, seed=7305):
        problem = sp.make_problem(model, joints, up)
        p = problem.parameters(0.0, 1.0)
        start = closed_form_pose(model, problem)
        xr = np.r_[start.position + rng.uniform(-0.005, 0.005, 3), rng.uniform(0.0, 0.3)]
        f, g, x, feet = (np.array(v).ravel() for v in f_red(xr, p))
        f_ref, g_ref = (np.array(v).ravel() for v in f_full(x, p))
        assert np.abs(feet).max() < 1e-12 and np.abs(g_ref[:sp.N_Q]).max() < 1e-12
        np.testing.assert_allclose(g, g_ref[sp.N_Q:], rtol=0, atol=1e-12)
        assert f == pytest.approx(f_ref[0], abs=1e-14)
        np.testing.assert_allclose(x[sp.X_T], xr[:3], rtol=0, atol=0)
        assert x[sp.X_S] == xr[3] and np.all(x[sp.X_W] == 0)


def test_the_vendored_daqp_is_the_one_casadi_was_built_against():
    """The generated SQP calls DAQP through CasADi's interface: the vendored headers must be
    the CasADi wheel's own, byte for byte, and every vendored file installs as package data."""
    import fnmatch
    import tomllib
    from pathlib import Path

    import casadi

    from hexopt.codegen.sources import DAQP_C, DAQP_DIR

    wheel = Path(casadi.__file__).parent / "include" / "daqp"
    ours = sorted((DAQP_DIR / "include" / "daqp").glob("*.h"))
    assert ours and all((wheel / h.name).read_bytes() == h.read_bytes() for h in ours)
    assert {c.stem for c in DAQP_C} >= {"api", "daqp", "factorization"}
    patterns = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["hexopt.codegen"]
    for f in DAQP_DIR.rglob("*"):
        if f.is_file():
            rel = str(f.relative_to(ROOT / "codegen"))
            assert any(fnmatch.fnmatch(rel, pat) for pat in patterns), rel
