"""The ingest stage: samples kept in their order, a camera frame counted once, the newest new frame seen."""

from __future__ import annotations

import numpy as np

from av4ev_cli.drive.ingest import Ingest
from av4ev_cli.drive.samples import CameraFrame, GnssFix, ImuSample, McsFeedback

IMG = np.zeros((2, 3, 3), np.uint8)


def test_samples_stay_in_order_and_the_newest_frame_is_seen():
    ingest = Ingest()
    imu, fix, mcs = ImuSample(0.01, 0.1, 0.0), GnssFix(0.02, 1.0, 2.0, 0.02, "rtk-fixed"), McsFeedback(0.03, 1.0, 0.0)
    f1, f2 = CameraFrame(0.0, IMG), CameraFrame(0.033, IMG)
    got = ingest([f1, imu, fix, f2, mcs])
    assert got.samples == [f1, imu, fix, f2, mcs] and got.frame is f2
    assert got.seen == [("camera", 0.0), ("camera", 0.033)]


def test_a_frame_no_newer_than_the_last_is_dropped():
    ingest = Ingest()
    first = CameraFrame(1.0, IMG)
    assert ingest([first]).frame is first
    again = ingest([CameraFrame(1.0, IMG), CameraFrame(0.5, IMG), ImuSample(1.01, 0.0, 0.0)])
    assert again.frame is None and again.seen == [] and len(again.samples) == 1
    newer = CameraFrame(1.033, IMG)
    assert ingest([newer]).frame is newer


def test_a_tick_without_samples():
    got = Ingest()([])
    assert got.samples == [] and got.frame is None and got.seen == []
