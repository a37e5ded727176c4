"""A calibrated run on another Maestro: its USB serial number against the calibration's
``[identity] maestro_serial_number`` gives one ``calibration_notes`` entry (and the ``start``
row's), and the run goes on; a port that cannot tell is not checked. On the scripted hardware
interface (``scripted.py``)."""

from __future__ import annotations

import pytest

from hexopt.runner import Runner

from scripted import rig, tilted_up
from test_accel_scale_notes import CONFIG, _calibration, _run


@pytest.mark.parametrize("serial,noted", [("00123456", False), ("00654321", True), (None, False)],
                         ids=["the-same-maestro", "another-maestro", "a-pty"])
def test_another_maestro_is_one_note_and_the_run_goes_on(model, tmp_path, serial, noted):
    s, rows = _run(model, _calibration(model, maestro_serial_number="00123456"), serial=serial, tmp_path=tmp_path)
    notes = [n for n in s.calibration_notes if "another Maestro" in n]
    assert notes == ([f"the calibration was made with another Maestro: USB serial number {serial} differs "
                      f"from the calibration's 00123456: another robot, or its controller was swapped (the "
                      f"corrections are for the servos and IMU calibrated; if this is another robot, "
                      f"calibrate it: hexopt calibrate)"] if noted else [])
    assert s.outcome == "done", s.message
    start = next(r for r in rows if r["event"] == "start")
    assert ("another Maestro" in start["detail"]) == noted


def test_a_controller_that_cannot_tell_is_not_checked(model):
    """PCA9685 boards, a test's port: no ``usb_serial_number``, no note."""
    servo, imu, servo_map, clock = rig(model, tilted_up(4.0))
    s = Runner(model, imu, servo, servo_map, config=CONFIG, now=clock.now, sleep=clock.sleep,
               calibration=_calibration(model, maestro_serial_number="00123456")).run()
    assert s.calibration_notes == [] and s.outcome == "done"




@pytest.mark.parametrize("rms,noted", [(1.2, False), (1.8, True)])
def test_a_loose_fit_is_one_note_and_the_run_goes_on(model, tmp_path, rms, noted):
    """A calibration whose fit left more than 1.5σ of residual: one ``calibration_notes`` entry
    (its stated σ understate its errors), the run levels as before."""
    s, _ = _run(model, _calibration(model, fit_rms_residual=rms), serial=None, tmp_path=tmp_path)
    notes = [n for n in s.calibration_notes if n.startswith("the calibration's fit left")]
    assert len(notes) == (1 if noted else 0), s.calibration_notes
    assert s.outcome == "done", s.message
