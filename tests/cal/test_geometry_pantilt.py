"""Pan-tilt stage mapping in orvs.geometry: the stage angles it returns put the
boresight exactly at the requested sensor angles."""

from __future__ import annotations

import numpy as np

from orvs import geometry as g


def test_pan_tilt_round_trip() -> None:
    ax, ay = np.meshgrid(np.radians(np.linspace(-15, 15, 7)), np.radians(np.linspace(-15, 15, 7)))
    pan, tilt = g.pan_tilt_from_angles(ax, ay)
    bx, by = g.angles_from_vector(g.vector_from_pan_tilt(pan, tilt))
    assert np.max(np.abs(bx - ax)) < 1e-12
    assert np.max(np.abs(by - ay)) < 1e-12
    # tilt differs from angle_y off the x axis (tan(ay) cos(ax)), by > 0.1 deg at the corner
    assert np.degrees(np.abs(tilt - ay)).max() > 0.1


def test_pan_tilt_agrees_with_planar_stage() -> None:
    # the same sensor angles through a planar stage at 3 m give the same direction
    ax, ay = np.radians(7.0), np.radians(-11.0)
    x, y = g.planar_stage_position(ax, ay, 3.0)
    u_planar = np.array([x, y, 3.0]) / np.linalg.norm([x, y, 3.0])
    u_pt = g.vector_from_pan_tilt(*g.pan_tilt_from_angles(ax, ay))
    assert np.allclose(u_planar, u_pt, atol=1e-12)
