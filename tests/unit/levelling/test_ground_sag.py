"""The ground estimate with the feet's sag under load (the calibration file's ``[load]``):
the file's keys, the loaded plane against the unloaded one, and the twin as built.

The tests that run the twin are in tests/twin/test_ground_sag_twin.py."""

import dataclasses
import math

import numpy as np
import pytest

from hexopt.calibration.file import CalibrationFileError, read
from hexopt.levelling.ground import Sag, estimate_ground, feet_normal
from hexopt.robot import kinematics as kin
from hexopt.robot import tilt


def _calibration(model):
    from hexopt.calibration.file import Calibration

    legs = model.leg_names
    return Calibration(model_sha256=model.sha256, model_name=model.name, date="2026-12-16T00:00:00+00:00",
                       method="test", temperature_c=25.0, imu_level=(0.01, -0.02), imu_level_sigma=(0.001, 0.001),
                       knee_gain={n: 1.0 for n in legs}, knee_gain_sigma={n: 0.01 for n in legs},
                       knee_offset={n: 0.0 for n in legs}, knee_offset_sigma={n: 0.01 for n in legs},
                       knee_compliance=5.2, com_xy=(-0.0016, 0.0022))


def test_load_round_trips_and_is_optional(model, tmp_path):
    cal = _calibration(model)
    path = tmp_path / "cal.toml"
    cal.write(path)
    back = read(path, model)
    assert back.knee_compliance == pytest.approx(5.2) and back.com_xy == pytest.approx((-0.0016, 0.0022))
    assert back.sag() == Sag(compliance=pytest.approx(5.2), com_xy=pytest.approx((-0.0016, 0.0022)))
    old = dataclasses.replace(cal, knee_compliance=None, com_xy=None)  # a file from before [load]
    old.write(path)
    assert "[load]" not in path.read_text()
    assert read(path, model).sag() is None


@pytest.mark.parametrize("text, names", [("knee_compliance_rad_per_m = -1.0\ncom_mm = [0, 0]", "knee_compliance"),
                                         ("knee_compliance_rad_per_m = 5.0\ncom_mm = [0]", "com_mm"),
                                         ("knee_compliance_rad_per_m = 5.0\ncom_mm = [0, 900]", "com_mm"),
                                         ("com_mm = [0, 0]", "knee_compliance")],
                         ids=["negative", "one-number", "absurd", "missing"])
def test_a_bad_load_table_is_refused_naming_the_key(model, tmp_path, text, names):
    cal = dataclasses.replace(_calibration(model), knee_compliance=None, com_xy=None)
    path = tmp_path / "cal.toml"
    path.write_text(cal.to_toml() + "\n[load]\n" + text + "\n")
    with pytest.raises(CalibrationFileError, match=names):
        read(path, model)


def test_coplanar_feet_give_the_same_plane_loaded_or_not(model):
    """Feet on one plane: any weighting of the least-squares plane is that plane; the load then
    only shifts the plane along z when the centre of mass is at the feet's centre of stiffness
    (a symmetric stance), so the normal is the unloaded one."""
    k, h = model.stance()
    rigid = feet_normal(model, k, h)
    loaded = feet_normal(model, k, h, sag=Sag(compliance=5.0, com_xy=(0.0, 0.0)))
    np.testing.assert_allclose(loaded, rigid, atol=1e-12)
    np.testing.assert_allclose(rigid, tilt.fit_plane(kin.feet(model, k, h))[0], atol=1e-12)


def test_an_off_centre_weight_tilts_the_loaded_plane_towards_it(model):
    """The centre of mass forward: the front feet carry more and sink more, so the plane the
    loaded feet stand on turns about the body's y axis against the unloaded one (pitch only)."""
    k, h = model.stance()
    n0 = feet_normal(model, k, h, sag=Sag(compliance=5.0, com_xy=(0.0, 0.0)))
    n1 = feet_normal(model, k, h, sag=Sag(compliance=5.0, com_xy=(0.05, 0.0)))
    assert tilt.angle_between(n0, n1) > math.radians(0.05)
    assert abs(n1[1]) < 1e-9  # the weight moved along x only: no roll
    g0 = estimate_ground(model, k, h, tilt.Z)
    g1 = estimate_ground(model, k, h, tilt.Z, sag=Sag(compliance=5.0, com_xy=(0.05, 0.0)))
    assert g0.inclination_deg == pytest.approx(0.0, abs=1e-9) and g1.inclination_deg > 0.05


@pytest.mark.parametrize("tilt_deg", [-7.6, -3.0, 3.0, 7.6])
def test_the_weight_along_gravity_loads_the_downhill_feet(model, tilt_deg):
    """The body tilted against gravity about its x axis (gravity-up leaning towards body +y
    raises the +y side): the weight's line through the centre of mass meets the feet's height
    downhill, by the body's height over the feet × tan(tilt) (93 mm × tan 7.6° = 12.4 mm on the
    reference stance), so the loaded plane is the one with the centre of mass moved there by
    hand: the downhill legs carry more and shorten more."""
    from hexopt.levelling.ground import gravity_footprint

    k, h = model.stance()
    a = math.radians(tilt_deg)
    up = np.array([0.0, math.sin(a), math.cos(a)])
    sag = Sag(compliance=5.0, com_xy=(0.003, -0.002))
    tips = kin.feet(model, k, h)
    height = -float(np.mean(tips[:, 2]))
    assert height == pytest.approx(0.093, abs=0.005)
    footprint = gravity_footprint(sag.com_xy, tips, up)
    np.testing.assert_allclose(footprint, [0.003, -0.002 - height * math.tan(a)], atol=1e-12)
    higher = gravity_footprint(sag.com_xy, tips, up, com_z=0.02)  # [body] com_mm 20 mm above the origin
    np.testing.assert_allclose(higher, [0.003, -0.002 - (height + 0.02) * math.tan(a)], atol=1e-12)
    by_hand = feet_normal(model, k, h, sag=Sag(5.0, tuple(footprint)))
    np.testing.assert_allclose(feet_normal(model, k, h, sag=sag, up=up), by_hand, atol=1e-12)
    along_z = feet_normal(model, k, h, sag=sag)
    # the weight towards -y (up leaning +y): the -y legs shorten under it, so in the body frame
    # the -y feet rise and the plane turns up towards -y (n_y grows); the other way round for -y
    assert np.sign(by_hand[1] - along_z[1]) == np.sign(tilt_deg)
    np.testing.assert_allclose(feet_normal(model, k, h, sag=sag, up=tilt.Z), along_z, atol=1e-12)
    g = estimate_ground(model, k, h, up, sag=sag)
    np.testing.assert_allclose(g.feet_normal, by_hand, atol=1e-12)
