"""The 3-DOF repositioning table (hexopt.levelling.serial_plan_table) on a coarse grid (two
headings, 10 deg inclinations; a second): its edges are the envelope's
(serial_reposition.reposition_row, bisected on its own), the entries beyond an edge hold the
placement just below it, the file round-trips and a bad one is refused naming the file and the
remedy, and the choice from it levels a slope the stance does not (33.5 deg facing uphill) and
refuses one beyond every entry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import ROOT

FREENOVE = ROOT / "models" / "freenove_big_hexapod.toml"


@pytest.fixture(scope="module")
def model():
    from hexopt.robot.model import load_model

    return load_model(FREENOVE)


@pytest.fixture(scope="module")
def table(model):
    from hexopt.levelling.serial_plan_table import compute_table

    return compute_table(model, yaw_step=math.pi, inclination_step=math.radians(10.0))


def test_the_edges_are_the_envelope_and_beyond_them_the_capped_placement(model, table):
    from hexopt.levelling.serial_plan_table import BELOW_EDGE
    from hexopt.levelling.serial_reposition import reposition_row

    assert table.feet.shape == (2, 5, 6, 3) and table.ok.all()
    for j, yaw in enumerate(table.yaw):
        edge = reposition_row(model, float(yaw)).max_inclination
        assert table.max_inclination[j] == pytest.approx(edge, abs=math.radians(0.02))
        beyond = table.inclination > table.max_inclination[j] - BELOW_EDGE
        assert np.allclose(table.planned[j, beyond], table.max_inclination[j] - BELOW_EDGE, atol=1e-9)
        assert np.allclose(table.planned[j, ~beyond], table.inclination[~beyond])
    assert math.degrees(table.max_inclination[0]) == pytest.approx(34.99, abs=0.05)  # docs/stepping.md


def test_the_file_round_trips_and_a_bad_one_is_refused(model, table, tmp_path):
    from hexopt.errors import RuntimeLibraryError
    from hexopt.levelling.serial_plan_table import read_table, write_table

    path = write_table(table, tmp_path / "serial_reposition.npz")
    back = read_table(path, model)
    assert np.array_equal(back.feet, table.feet) and back.model_sha256 == model.sha256
    with np.load(path) as z:
        data = {k: z[k] for k in z.files}
    for key, value, says in (("model_sha256", "0" * 64, "another model file"), ("format", 99, "format 99"),
                             ("problem", "rod-linkage", "'rod-linkage' legs")):
        bad = tmp_path / f"bad_{key}.npz"
        with open(bad, "wb") as fh:
            np.savez(fh, **{**data, key: np.array(value)})
        with pytest.raises(RuntimeLibraryError, match="rebuild") as e:
            read_table(bad, model)
        assert says in str(e.value) and str(bad) in str(e.value)
    with pytest.raises(RuntimeLibraryError, match="missing"):
        read_table(tmp_path / "none.npz", model)


def test_the_choice_levels_what_the_stance_does_not_and_refuses_beyond(model, table):
    from hexopt.levelling.serial_path import feet_of
    from hexopt.levelling.serial_placement import levels
    from hexopt.levelling.serial_plan_table import choose_feet
    from hexopt.robot import tilt

    q0 = np.array([leg.stance for leg in model.legs])
    n = tilt.fit_plane(feet_of(model, q0))[0]
    up = tilt.up_on_slope(math.radians(33.5), 0.0, n)
    assert not levels(model, q0, up)[0]
    c = choose_feet(model, table, q0, up, math.radians(33.5), 0.0)
    assert c.placement is not None and "34.89 deg" in c.note, c.note  # the entry just below the edge
    assert levels(model, c.placement.joints, up)[0]
    steep = tilt.up_on_slope(math.radians(37.0), 0.0, n)
    refused = choose_feet(model, table, q0, steep, math.radians(37.0), 0.0)
    assert refused.placement is None and "none of the" in refused.note
