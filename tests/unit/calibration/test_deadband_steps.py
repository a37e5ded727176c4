"""The dead band from stepped pulses (hexopt.calibration.deadband): the row algebra on exact
triggers, and the probe on synthetic servos written here independently of the twin (a play
operator with the stop point drawn in the band, the body's turn proportional to the setpoint
change plus white noise)."""

import math

import numpy as np
import pytest

from hexopt.calibration import deadband as db


class PlayServo:
    """A servo whose setpoint moves when the command leaves ±band/2 around it, and then stops
    at ``command - e``, ``e`` uniform in ±band/2 (``edge``: at the band's edge instead)."""

    def __init__(self, band_us, start_us, rng, edge=False):
        self.h, self.s, self.rng, self.edge = band_us / 2, float(start_us), rng, edge

    def command(self, c):
        """Take command ``c`` (µs); returns the setpoint's change, µs."""
        if abs(c - self.s) <= self.h:
            return 0.0
        old = self.s
        e = math.copysign(self.h, c - old) if self.edge else self.rng.uniform(-self.h, self.h)
        self.s = c - e
        return self.s - old


def run_probe(band_us, seed, *, k=2.5e-4, noise=3e-5, edge=False, step_us=db.STEP_US):
    """The probe on a :class:`PlayServo`: (estimate, the noise σ given to the fit). Each window
    turns the body by ``k`` rad per µs of setpoint change plus ``noise`` rad of white noise."""
    rng = np.random.default_rng(seed)
    servo = PlayServo(band_us, 1500.0 + rng.uniform(-band_us / 2, band_us / 2), rng, edge=edge)
    probe = db.BandProbe(start_us=1500.0, threshold_rad=db.DETECT_SIGMAS * noise,
                         limits_us=(1400.0, 1600.0), step_us=step_us)
    for _ in range(2000):
        if probe.done:
            break
        move = servo.command(probe.command_us)
        turn = k * move + rng.normal(0.0, noise)
        if probe.observe(turn):
            probe.settled(k * move + rng.normal(0.0, noise))
    return probe.estimate(noise), probe


def test_exact_rows_give_the_band_and_the_scale():
    """Triggers built by hand from s_j = c_j - d_j (h + u_j) with every overshoot u at δ/2
    (the mean the rows take out): the fit returns B and 1/k exactly, and σ is the prior's."""
    B, inv_k, step = 6.0, 4000.0, 0.5
    moves = [2.0, 1.0, -3.5, -0.5, 2.5, 4.0, -1.5]  # the setpoint change at each trigger, µs
    dirs = [1, 1, -1, -1, 1, 1, -1]
    s, triggers = 1500.0, []
    for d, m in zip(dirs, moves):
        c = s + d * (B / 2 + step / 2)
        triggers.append(db.Trigger(c, d, m / inv_k))
        s += m
    est = db.fit_band(triggers, step, 0.0)
    assert est.band_us == pytest.approx(B, abs=1e-9)
    assert est.us_per_rad == pytest.approx(inv_k, rel=1e-9)
    assert (est.rows, est.reversals) == (6, 3)
    assert est.sigma_us > 0


def test_too_few_or_one_kind_of_row_is_no_estimate():
    t = [db.Trigger(1500.0 + i, 1, 1e-4) for i in range(6)]  # same way only: no band
    assert db.fit_band(t, 0.5, 1e-5) is None
    assert db.fit_band(t[:3], 0.5, 1e-5) is None


@pytest.mark.parametrize("band", [2.0, 3.5, 5.0, 8.0])
def test_probe_measures_a_random_stop_servo_within_its_sigma(band):
    """Over 12 seeds per band: every estimate within 3.5σ, and the errors' rms in σ between
    0.5 and 1.6 (the stated σ is neither far too wide nor too narrow)."""
    z = []
    for seed in range(12):
        est, _ = run_probe(band, seed)
        assert est is not None
        z.append((est.band_us - band) / est.sigma_us)
        assert abs(z[-1]) < 3.5, (seed, est)
    assert 0.5 < math.sqrt(np.mean(np.square(z))) < 1.6


def test_probe_tells_bands_apart():
    """A 2.5 µs and a 7 µs servo measure more than 3 µs apart (the test can fail)."""
    a, _ = run_probe(2.5, 1)
    b, _ = run_probe(7.0, 1)
    assert b.band_us - a.band_us > 3.0


def test_edge_stop_servo_too_small_to_see_is_no_estimate():
    """A servo that stops at its band's edge follows each step by one step: with k δ under the
    threshold no move stands out and the probe gives up rather than report a band."""
    est, probe = run_probe(5.0, 2, edge=True, k=1e-4, noise=3e-5)
    assert est is None
    assert probe.stopped is not None and "no move" in probe.stopped


def test_edge_stop_servo_seen_step_by_step_is_measured():
    """Steps large enough to see one by one: every step is a trigger. The rows take the step's
    overshoot past the band's edge for δ/2 on average; a servo that follows the steps overshoots
    by a whole δ each time, so its band reads up to one step wide (here, with the band a whole
    number of steps, exactly one): between B and B + δ, to the noise."""
    est, _ = run_probe(5.0, 3, edge=True, k=1e-3, noise=3e-5)
    assert est is not None
    assert 5.0 - 3 * est.sigma_us < est.band_us < 5.0 + db.STEP_US + 3 * est.sigma_us
    assert est.band_us > 5.0 + db.STEP_US / 2  # the bias is there: the test sees it


def test_probe_stays_inside_its_limits():
    probe = db.BandProbe(start_us=1500.0, threshold_rad=1.0, limits_us=(1499.0, 1501.0))
    sent = []
    while not probe.done:
        sent.append(probe.command_us)
        probe.observe(0.0)
    assert all(1499.0 <= c <= 1501.0 for c in sent)
    assert "pulse limit" in probe.stopped
