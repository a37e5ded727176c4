"""The fault matrix: every ``--fault`` on the default scenario (the Fig. 7 placement, ±0.3°,
seed 0) through the real command line (``python -m hexopt`` in a subprocess, so the exit
code is tested), on the robot as drawn (``--ideal``) and on the as-built robot.

The requirements of each row are the fault matrix's (:func:`hexopt.bench.fault_matrix.evaluate_fault_row`,
one place for the rule; ``make faults`` prints the same rows): "done" rows end levelled,
exit 0, the twin's true tilt ≤ 0.45°; "fault" rows end as outcome "fault", exit 2, a message
naming the part, one ``error:`` line, nothing commanded after the fault, a log with every
sample read and a ``fault`` and an ``end`` row, and the summary JSON; ``imu-reset`` is either,
never a wrong "done"; ``maestro-home`` re-synchronises and levels, with the Maestro's errors
in the summary. The PCA9685 twin's rows run its model on the robot as drawn
(:func:`hexopt.bench.fault_matrix.fault_robots`): ``pca9685-reset`` restarts the board and
levels (the reset among ``maestro_errors``, ``reinits`` counted, a ``reinit`` row after the
reset), ``pca9685-unplug`` is a fault naming the board's address, the bus and "Remote I/O
error", ``pca9685-i2c-flaky`` levels with the board's retries in ``i2c_retries``,
``pca9685-stuck`` is the body-response fault. The 3-DOF rows run the baseline and every
Maestro fault on the Freenove robot (``models/freenove_big_hexapod.toml``), the baseline and
every PCA9685 fault on its two-board variant (``models/freenove_big_hexapod_pca9685.toml``),
each as drawn and as built (build seed 0) with the twin benchmark's calibration of that build,
judged by the same rule. The judge itself is tested below on made-up runs, so it can fail.
"""

from __future__ import annotations

import pytest

pytest.importorskip("mujoco")

from hexopt.bench import fault_matrix as fm  # noqa: E402
from hexopt.servo import protocol as proto  # noqa: E402
from hexopt.sim.faults import FAULTS, Observation  # noqa: E402

pytestmark = pytest.mark.faults


@pytest.fixture(scope="session")
def as_built_calibration(tmp_path_factory):
    """The as-built robot's calibration (``hexopt calibrate --sim``, ~40 s, once)."""
    return fm.as_built_calibration(tmp_path_factory.mktemp("calibration"))


def _explain(r, failed) -> str:
    lines = [f"{r.case} on {r.robot}: " + "; ".join(f"{c.name}: {c.detail}" for c in failed),
             "argv: hexopt " + " ".join(r.argv)]
    lines += ["stdout: " + ln for ln in r.stdout.strip().splitlines()[-12:]]
    lines += ["stderr: " + ln for ln in (r.traceback or r.stderr).strip().splitlines()[-8:]]
    return "\n".join(lines)


#: As-built rows whose only failed check may be the true-tilt bound: a known shortfall, not a
#: fault-handling one. None left: `push` was one (0.49 deg of true tilt against the 0.45 deg
#: bound with the calibration before the stand step, whose level reference was 0.18 deg off in
#: pitch); with the stand step it ends at 0.09 deg. Kept as the one place to name such a row,
#: with the measured tilt in the reason, should a change of the twin bring one back.
AS_BUILT_TILT_SHORTFALL: set = set()


#: Every fault row: each fault on the robots its twin runs (the PCA9685's: as drawn only).
ROWS = [(name, robot) for name in [fm.BASELINE, *FAULTS] for robot in fm.fault_robots(name)]


@pytest.mark.parametrize("name, robot", ROWS, ids=[f"{n}-{r}" for n, r in ROWS])
def test_fault_row(name, robot, tmp_path, request):
    cal = request.getfixturevalue("as_built_calibration") if robot == "as-built" else None
    if name in FAULTS and FAULTS[name].controller == "pca9685":
        request.getfixturevalue("pca9685_model")  # its compiled solver current
    r = fm.run_fault_row(name, robot, tmp_path, calibration=cal)
    checks = fm.evaluate_fault_row(r)
    failed = [c for c in checks if not c.ok]
    if (robot == "as-built" and name in AS_BUILT_TILT_SHORTFALL and failed
            and all(c.name.startswith("true tilt") for c in failed)):
        pytest.xfail("as built: " + "; ".join(f"{c.name}: {c.detail}" for c in failed))
    assert not failed, _explain(r, failed)


#: Every 3-DOF fault row, ``(controller, robot, name)``: the baseline and each Maestro fault on
#: the Freenove robot, the baseline and each PCA9685 fault on its two-board variant, as drawn
#: and as built.
SERIAL_ROWS = [(c, robot, n) for _, c, robot, n in fm.fault_runs([fm.BASELINE, *FAULTS], leg_kinds=("serial-3dof",))]
SERIAL_MODELS = {"maestro": "models/freenove_big_hexapod.toml", "pca9685": "models/freenove_big_hexapod_pca9685.toml"}

@pytest.fixture(scope="session")
def serial_calibrations(freenove_build, freenove_pca9685_build):
    """Each Freenove model's calibration of build seed 0 (the twin benchmark's: cached in
    build/<model>/, else made, ~15-35 s each)."""
    return {c: fm.serial_calibration(fm.fault_model(fm.BASELINE, "serial-3dof", c)) for c in SERIAL_MODELS}


@pytest.mark.parametrize("controller, robot, name", SERIAL_ROWS, ids=[f"{n}-{c}-{r}" for c, r, n in SERIAL_ROWS])
def test_fault_row_3dof(controller, robot, name, tmp_path, request):
    cal = request.getfixturevalue("serial_calibrations")[controller] if robot == "as-built" else None
    request.getfixturevalue("freenove_build" if controller == "maestro" else "freenove_pca9685_build")
    r = fm.run_fault_row(name, robot, tmp_path, calibration=cal, leg_kind="serial-3dof", controller=controller)
    assert SERIAL_MODELS[controller] in " ".join(r.argv)
    assert ("--calibration" in r.argv) == (robot == "as-built")
    failed = [c for c in fm.evaluate_fault_row(r) if not c.ok]
    assert not failed, _explain(r, failed)


# -- the judge can fail --------------------------------------------------------------------

def _fake_run(case, *, outcome, exit_code, tilt_deg, message="", events=("sample", "end"),
              moves_after=(), struck=2.0, stderr="", maestro_errors=None, samples_read=1,
              event_t=None, leg_kind="rod-linkage-2dof", robot="ideal", **summary_extra):
    """A RowResult as a run would leave it, with what the twin saw (``event_t``: each event
    row's time, default 2.5 s; ``summary_extra``: more summary keys)."""
    records = ({"fault": case, "fired_at_s": struck, "detail": ""},) if case in FAULTS else ()
    seen = Observation(true_tilt_deg=tilt_deg, faults=records,
                       move_commands=tuple((t, proto.SET_TARGET) for t in moves_after),
                       samples_delivered=samples_read, data_reads=samples_read)
    summary = {"outcome": outcome, "message": message, **summary_extra}
    if maestro_errors is not None:
        summary["maestro_errors"] = maestro_errors
    times = event_t or ["2.5"] * len(events)
    log = [{"event": e, "t_s": str(t)} for e, t in zip(events, times)]
    return fm.RowResult(case=case, robot=robot, argv=[], leg_kind=leg_kind, exit_code=exit_code,
                        stderr=stderr, summary=summary, log=log, observed=seen)


def _failed(r) -> set:
    return {c.name for c in fm.evaluate_fault_row(r) if not c.ok}


GOOD_FAULT = dict(outcome="fault", exit_code=2, tilt_deg=7.6,
                  message="MPU-6050 on I2C bus twin: IMU data not updating",
                  events=("sample", "fault", "end"), stderr="error: IMU data not updating\n")


def test_judge_passes_a_correct_fault_run():
    assert _failed(_fake_run("imu-constant", **GOOD_FAULT)) == set()


def test_judge_flags_a_wrong_done_on_a_constant_imu():
    """The issue's case: a noise-free 1 g reported "done" at 7.6 deg of true tilt, exit 0."""
    r = _fake_run("imu-constant", outcome="done", exit_code=0, tilt_deg=7.6)
    assert {"exit 2", "outcome fault", "message names the part", "log has a fault row"} <= _failed(r)


def test_judge_flags_a_wrong_done_after_an_imu_reset():
    r = _fake_run("imu-reset", outcome="done", exit_code=0, tilt_deg=1.2)
    assert _failed(r) == {"true tilt <= 0.45 deg"}
    assert _failed(_fake_run("imu-reset", outcome="done", exit_code=0, tilt_deg=0.2)) == set()
    assert _failed(_fake_run("imu-reset", outcome="gave_up", exit_code=1, tilt_deg=0.2)) \
        == {"done or fault"}


@pytest.mark.parametrize("change, failed", [
    (dict(moves_after=(2.4,)), "nothing commanded after the fault"),
    (dict(message="slope beyond reach"), "message names the part"),
    (dict(stderr=""), "one error: line"),
    (dict(events=("sample", "fault")), "log ends with an end row"),
    (dict(samples_read=5), "log holds every sample read"),
    (dict(struck=None), "the fault struck"),
    (dict(exit_code=1), "exit 2"),
], ids=["command-after", "part-not-named", "no-error-line", "no-end-row", "lost-samples",
        "never-struck", "exit-1"])
def test_judge_flags_each_broken_fault_requirement(change, failed):
    r = _fake_run("i2c-dead", **{**GOOD_FAULT, "message": "MPU-6050 on I2C bus twin: EIO",
                                 **change})
    assert _failed(r) == {failed}


def test_judge_needs_the_maestro_errors_for_maestro_home():
    ok = dict(outcome="done", exit_code=0, tilt_deg=0.1)
    assert _failed(_fake_run("maestro-home", **ok, maestro_errors=["Serial protocol error"])) == set()
    assert _failed(_fake_run("maestro-home", **ok, maestro_errors=[])) == {"maestro_errors in the summary"}
    assert _failed(_fake_run("maestro-home", **ok)) == {"maestro_errors in the summary"}
    assert _failed(_fake_run("maestro-home", **{**ok, "tilt_deg": 2.2},
                             maestro_errors=["Serial protocol error"])) == {"true tilt <= 0.45 deg"}


RESET_ERROR = ("PCA9685 board 0 (0x40) on I2C bus twin: reset (asleep, outputs stopped): MODE1 0x11, "
               "MODE2 0x04, PRE_SCALE 30 (wrote 0x20, 0x04, 121)")
GOOD_REINIT = dict(outcome="done", exit_code=0, tilt_deg=0.2, maestro_errors=[RESET_ERROR], reinits=1,
                   events=("sample", "maestro_errors", "reinit", "resync", "done", "end"),
                   event_t=[2.0, 2.6, 2.6, 2.7, 3.0, 3.0])


def test_judge_needs_the_board_restarted_after_its_reset():
    assert _failed(_fake_run("pca9685-reset", **GOOD_REINIT)) == set()
    assert _failed(_fake_run("pca9685-reset", **{**GOOD_REINIT, "reinits": 0})) == {"reinits >= 1 in the summary"}
    assert _failed(_fake_run("pca9685-reset", **{**GOOD_REINIT, "maestro_errors": []})) \
        == {"the reset in maestro_errors"}
    early = {**GOOD_REINIT, "event_t": [1.0, 1.5, 1.5, 1.6, 3.0, 3.0]}  # a restart before the reset
    assert _failed(_fake_run("pca9685-reset", **early)) == {"a reinit row after the reset"}
    assert _failed(_fake_run("pca9685-reset", **{**GOOD_REINIT, "tilt_deg": 1.2})) == {"true tilt <= 0.45 deg"}


def test_judge_needs_the_boards_retries_for_a_flaky_shared_bus():
    ok = dict(outcome="done", exit_code=0, tilt_deg=0.2)
    both = {"MPU-6050 on I2C bus twin address 0x68": 13, "PCA9685 0x40 on I2C bus twin": 3}
    assert _failed(_fake_run("pca9685-i2c-flaky", **ok, i2c_retries=both)) == set()
    imu_only = {"MPU-6050 on I2C bus twin address 0x68": 13}
    assert _failed(_fake_run("pca9685-i2c-flaky", **ok, i2c_retries=imu_only)) == {"the board's retries in i2c_retries"}
    assert _failed(_fake_run("pca9685-i2c-flaky", **ok)) == {"the board's retries in i2c_retries"}


GONE = ("PCA9685 board 0 (0x40) on I2C bus twin: write of 44 byte(s) at 0x0A failed (Remote I/O error): no device "
        "acknowledges 0x40: check its power, SDA/SCL and address pins (`i2cdetect -y twin` lists what answers); "
        "tried 4 times")


def test_judge_needs_the_board_its_bus_and_the_errno_named_when_it_leaves():
    good = {**GOOD_FAULT, "message": GONE, "stderr": f"error: {GONE}\n"}
    assert _failed(_fake_run("pca9685-unplug", **good)) == set()
    vague = {**good, "message": "PCA9685 board 0 on I2C bus twin: write failed (Input/output error)"}
    assert _failed(_fake_run("pca9685-unplug", **vague)) == {"message names 0x40, I2C bus, Remote I/O error"}


def test_judge_of_a_quiet_fault_counts_the_commands_from_the_fault_row():
    """A stuck output shows only in the body's response: the rest of the first move's ramp,
    sent after it struck (2.0 s) and before the fault row (2.5 s), is no command after the
    fault; one after the row is."""
    quiet = {**GOOD_FAULT, "message": "the body did not respond as commanded: ...",
             "stderr": "error: the body did not respond as commanded\n"}
    assert _failed(_fake_run("pca9685-stuck", **quiet, moves_after=(2.1, 2.3))) == set()
    assert _failed(_fake_run("pca9685-stuck", **quiet, moves_after=(2.6,))) == {"nothing commanded after the fault"}
    loud = {**quiet, "message": "the body did not respond as commanded (servo)"}
    assert _failed(_fake_run("servo-stall", **loud, moves_after=(2.1,))) == {"nothing commanded after the fault"}


def test_a_stall_on_3dof_legs_counts_the_commands_from_the_fault_row():
    """On 3-DOF legs the first move is a body path of many commands: the rest of it, sent after
    the joint jammed (2.0 s) and before the fault row (2.5 s), is no command after the fault;
    one after the row is. On rod-linkage legs the same commands fail the row."""
    stall = {**GOOD_FAULT, "message": "the body did not respond as commanded: ...",
             "stderr": "error: the body did not respond as commanded\n"}
    assert _failed(_fake_run("servo-stall", **stall, moves_after=(2.1, 2.3), leg_kind="serial-3dof")) == set()
    assert _failed(_fake_run("servo-stall", **stall, moves_after=(2.6,), leg_kind="serial-3dof")) \
        == {"nothing commanded after the fault"}
    assert _failed(_fake_run("servo-stall", **stall, moves_after=(2.1,))) == {"nothing commanded after the fault"}


def test_a_stall_on_the_rod_linkage_robot_as_built_counts_from_the_fault_row():
    """As built, a knee jammed halfway lets the body turn 72-97 % of the way, both sides of the
    response judge's 85 %: the next command (2.1 s, before the fault row at 2.5 s) may be the
    one that shows it; one after the row still fails. As drawn (rigid: 72 %) it fails."""
    stall = {**GOOD_FAULT, "message": "the body did not respond as commanded: ...",
             "stderr": "error: the body did not respond as commanded\n"}
    assert _failed(_fake_run("servo-stall", **stall, moves_after=(2.1,), robot="as-built")) == set()
    assert _failed(_fake_run("servo-stall", **stall, moves_after=(2.6,), robot="as-built")) \
        == {"nothing commanded after the fault"}
    assert _failed(_fake_run("servo-stall", **stall, moves_after=(2.1,), robot="ideal")) \
        == {"nothing commanded after the fault"}
    assert _failed(_fake_run("imu-constant", **GOOD_FAULT, moves_after=(2.1,), robot="as-built")) \
        == {"nothing commanded after the fault"}  # a loud fault stays counted from its strike


def test_the_3dof_rows_run_each_freenove_model_as_drawn_and_as_built():
    kind = "serial-3dof"
    assert fm.fault_robots("push", leg_kind=kind) == fm.fault_robots("pca9685-reset", leg_kind=kind) == fm.ROBOTS
    assert fm.fault_model("servo-stall", kind).name == "freenove_big_hexapod.toml"
    assert fm.fault_model("pca9685-stuck", kind).name == "freenove_big_hexapod_pca9685.toml"
    assert fm.fault_model(fm.BASELINE, kind, "pca9685").name == "freenove_big_hexapod_pca9685.toml"
    each = [("maestro", fm.BASELINE), ("pca9685", fm.BASELINE)] + [(spec.controller, n) for n, spec in FAULTS.items()]
    assert SERIAL_ROWS == [(c, r, n) for r in fm.ROBOTS for c, n in each]
    assert sum(c == "pca9685" for c, _, _ in SERIAL_ROWS) == 10 and len(SERIAL_ROWS) == 36
    tasks = fm.matrix_tasks(["push", "pca9685-unplug"], ("ideal",), bad_inputs=False, leg_kinds=(kind,))
    assert [(t.name, t.robot, t.label, t.controller) for t in tasks] == [
        ("push", "ideal", "3-DOF ideal", "maestro"), ("pca9685-unplug", "ideal", "3-DOF PCA9685 ideal", "pca9685")]
    assert fm.robot_label("as-built", ["--calibration", "c"], kind, "pca9685") == "3-DOF PCA9685 as-built"
    with pytest.raises(ValueError, match="unknown leg kinds: wheels"):
        fm.matrix_tasks(["push"], ("ideal",), bad_inputs=False, leg_kinds=("wheels",))


def test_the_pca9685_rows_run_its_model_as_drawn_and_the_others_are_unchanged():
    assert fm.fault_robots("pca9685-reset") == ("ideal",) and fm.fault_robots("servo-stall") == fm.ROBOTS
    assert fm.fault_robots(fm.BASELINE) == fm.ROBOTS
    assert fm.fault_model("pca9685-stuck").name == "paper_hexapod_pca9685.toml" and fm.fault_model("push") is None
    tasks = fm.matrix_tasks(["pca9685-unplug", "push"], ("ideal",), bad_inputs=False,
                            leg_kinds=("rod-linkage-2dof",))
    assert [(t.name, t.robot) for t in tasks] == [("pca9685-unplug", "ideal"), ("push", "ideal")]
    both = fm.matrix_tasks(["pca9685-unplug", "push"], ("ideal",), bad_inputs=False)
    assert [(t.name, t.label) for t in both] == [("pca9685-unplug", "ideal"), ("push", "ideal"),
                                                 ("pca9685-unplug", "3-DOF PCA9685 ideal"), ("push", "3-DOF ideal")]


def test_observation_round_trips_and_refuses_other_json(tmp_path):
    seen = Observation(true_tilt_deg=0.2, faults=({"fault": "push", "fired_at_s": 1.5, "detail": "x"},),
                       move_commands=((0.5, proto.SET_TARGET), (2.0, proto.GO_HOME)),
                       samples_delivered=10, data_reads=11)
    seen.write(tmp_path / "seen.json")
    back = Observation.read(tmp_path / "seen.json")
    assert back == seen and back.move_commands_after(1.0) == [(2.0, proto.GO_HOME)]
    (tmp_path / "other.json").write_text('{"outcome": "done"}')
    with pytest.raises(ValueError, match="not a fault observation"):
        Observation.read(tmp_path / "other.json")


def test_count_line_is_plain():
    rows = [fm.MatrixRow("a", "ideal", "", "", (fm.Check("x", True),)),
            fm.MatrixRow("b", "ideal", "", "", (fm.Check("x", False),)),
            fm.MatrixRow("c", "-", "", "", (fm.Check("x", True), fm.Check("y", True)))]
    assert fm.format_count(rows) == "2 passed, 1 failed"


def test_robot_columns():
    assert fm.robot_args("ideal") == ["--ideal"] and fm.robot_args("ideal", "cal.toml") == ["--ideal"]
    assert fm.robot_args("as-built") == []
    assert fm.robot_args("as-built", "cal.toml") == ["--calibration", "cal.toml"]
    with pytest.raises(ValueError, match="unknown robot"):
        fm.robot_args("robot")
    assert fm.robot_label("as-built", []) == "as-built, uncalibrated"
    assert fm.robot_label("as-built", ["--calibration", "c"]) == "as-built"


# -- the bad-input rows ----------------------------------------------------------------------

@pytest.mark.parametrize("case", fm.BAD_INPUTS, ids=[c.name for c in fm.BAD_INPUTS])
def test_bad_input_row(case, tmp_path):
    """One ``error:`` line naming what is wrong, exit 2, no traceback (and nothing sent to
    the Maestro; the summary and log written where the case asks for them)."""
    r = fm.run_bad_input(case, tmp_path)
    failed = [c for c in fm.evaluate_bad_input(case, r) if not c.ok]
    assert not failed, _explain(r, failed)
