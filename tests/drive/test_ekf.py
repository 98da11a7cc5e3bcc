"""EKF: prediction, Q scaled with the step, innovation sign, wrapped heading, gates, lever arm, dropouts."""

from __future__ import annotations

import math

import numpy as np
import pytest

from av4ev_cli.drive.drive_config import EkfConfig
from av4ev_cli.drive.ekf import Ekf, wrap


def make(x=0.0, y=0.0, yaw=0.0) -> Ekf:
    f = Ekf(EkfConfig())
    f.reset(x, y, yaw, 0.0)
    f.heading_known = True
    return f


def test_wrap_is_half_open():
    assert wrap(math.pi) == pytest.approx(math.pi)
    assert wrap(-math.pi) == pytest.approx(math.pi)
    assert wrap(3 * math.pi / 2) == pytest.approx(-math.pi / 2)


def test_prediction_follows_the_unicycle():
    f = make(yaw=math.pi / 2)
    f.set_inputs(2.0, 0.0)
    for _ in range(50):
        f.predict(0.02)
    assert f.pose[0] == pytest.approx(0.0, abs=1e-9)
    assert f.pose[1] == pytest.approx(2.0)
    f.set_inputs(0.0, 0.5)
    f.predict(1.0)
    assert f.pose[2] == pytest.approx(math.pi / 2 + 0.5)


def test_process_noise_does_not_depend_on_the_rate():
    a, b = make(), make()
    a.predict(1.0)
    for _ in range(100):
        b.predict(0.01)
    np.testing.assert_allclose(np.diag(a.P), np.diag(b.P), rtol=1e-9)
    # 1 s is 50 steps of dt0 = 0.02 s at 0.1 each
    assert a.P[0, 0] == pytest.approx(1.0 + 50 * 0.1)


def test_innovation_pulls_toward_the_observation():
    f = make()
    assert f.update_position(0.0, 0.5, -0.3, 0.1)
    x, y, _ = f.pose
    assert 0.4 < x <= 0.5 and -0.3 <= y < -0.2  # the paper's sign would push the other way


def test_heading_innovation_is_wrapped():
    f = make(yaw=math.radians(179))
    assert f.update_heading(0.0, math.radians(-179), 0.01)
    yaw = f.pose[2]
    assert abs(wrap(yaw - math.pi)) < math.radians(1.5)  # near +-180, not pulled through 0


def test_gates_reject_outliers():
    f = make()
    for _ in range(5):
        f.update_position(0.0, 0.0, 0.0, 0.02)
    assert not f.update_position(0.0, 5.0, 0.0, 0.02)  # 9.21 gate, 2 dof
    assert f.pose[0] == pytest.approx(0.0, abs=0.01)
    f.update_heading(0.0, 0.0, 0.01)
    p = f.P
    p[2, 2] = 1e-4
    f.P = p  # (P is a copy: set whole)
    assert not f.update_heading(0.0, 0.5, 0.01)  # 6.63 gate, 1 dof


def test_many_rejects_reinitialise_on_the_fix():
    f = make()
    f.P = np.eye(3) * 1e-6
    for _ in range(EkfConfig().reset_after_rejects):
        f.update_position(0.0, 50.0, 0.0, 0.02)
    assert f.pose[0] == pytest.approx(50.0)


def test_lever_arm_maps_the_antenna_to_the_rear_axle():
    f = make(x=10.0, y=0.0, yaw=math.pi / 2)
    f.P = np.diag([1.0, 1.0, 1e-8])
    # antenna 0.3 m ahead of the rear axle: facing north it reads 0.3 m north of the axle
    for _ in range(20):
        f.update_position(0.0, 10.0, 0.3 + 2.0, 0.02, lever_m=(0.3, 0.0))
    assert f.pose[0] == pytest.approx(10.0, abs=0.01)
    assert f.pose[1] == pytest.approx(2.0, abs=0.01)


def test_dropout_predicts_only_and_covariance_grows():
    f = make()
    f.set_inputs(3.0, 0.0)
    p0 = f.P[0, 0]
    f.predict_to(2.0)
    assert f.pose[0] == pytest.approx(6.0)
    assert f.P[0, 0] > p0 + 5.0
    assert not f.update_position(2.0, math.nan, 0.0, 0.02)


def test_uninitialised_filter_starts_on_the_first_fix():
    f = Ekf(EkfConfig())
    assert f.update_position(1.0, 3.0, 4.0, 0.02)
    assert f.initialised and f.pose[:2] == pytest.approx((3.0, 4.0))


def test_lateral_lever_arm_of_the_rear_side_antenna():
    """The AV4EV's main antenna sits on a rear side (antenna_y_m != 0): the fix is beside the axle."""
    for yaw, ant in ((0.0, (10.3, 0.45)), (math.pi / 2, (9.55, 0.3))):
        f = make(x=10.0, y=0.0, yaw=yaw)
        f.P = np.diag([1.0, 1.0, 1e-8])
        for _ in range(20):
            f.update_position(0.0, ant[0], ant[1], 0.02, lever_m=(0.3, 0.45))
        assert f.pose[0] == pytest.approx(10.0, abs=0.01)
        assert f.pose[1] == pytest.approx(0.0, abs=0.01)
