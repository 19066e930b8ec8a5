"""Exact box hydrostatics: floating draft and buoyancy at heel/trim against independent truth.

The truth here is a different method: column quadrature. The box footprint is cut into a
fine x-y grid (midpoint rule); in each column the wet z-interval below the tilted plane is
found in closed form, giving the volume and its first moments. hull.py integrates vertex
formulas instead; the two share nothing but the geometry.
"""

import math

import numpy as np
import pytest

from amphib_dynamics import hull
from amphib_dynamics.params import G_MPS2, SimParams, updated


def _truth(boxes: tuple[hull.Box, ...], roll: float, pitch: float, d: float,
           n_grid: int = 600) -> tuple[float, np.ndarray]:
    n = np.array([-math.sin(pitch), math.sin(roll) * math.cos(pitch),
                  math.cos(roll) * math.cos(pitch)])
    vol = 0.0
    mom = np.zeros(3)
    for b in boxes:
        hx = 2 * b.ax / n_grid
        hy = 2 * b.ay / n_grid
        x = b.cx - b.ax + hx * (np.arange(n_grid) + 0.5)
        y = b.cy - b.ay + hy * (np.arange(n_grid) + 0.5)
        xx, yy = np.meshgrid(x, y, indexing='ij')
        z0, z1 = b.cz - b.az, b.cz + b.az
        ztop = np.clip((d - n[0] * xx - n[1] * yy) / n[2], z0, z1)  # n_z > 0 here
        hgt = ztop - z0
        da = hx * hy
        vol += float(np.sum(hgt) * da)
        mom += np.array([np.sum(xx * hgt), np.sum(yy * hgt),
                         np.sum(0.5 * (ztop ** 2 - z0 ** 2))]) * da
    return vol, mom / vol


def test_box_floats_at_draft_m_over_rho_L_B() -> None:
    for mass, rho in ((25000.0, 1000.0), (18000.0, 1025.0), (40000.0, 1000.0)):
        p = updated(SimParams(), {'side_bodies.enabled': False, 'vehicle.mass_kg': mass,
                                  'water.density_kg_m3': rho, 'hull.depth_m': 3.0})
        boxes = hull.vehicle_boxes(p)
        d = hull.float_equilibrium(boxes, mass, rho)
        keel_below_cg = p.vehicle.cg_height_m - p.hull.keel_clearance_m
        draft = d + keel_below_cg
        truth = mass / (rho * p.hull.length_m * p.hull.beam_m)
        assert abs(draft - truth) / truth < 0.005
        vol, _, awp = hull.immersion(boxes, 0.0, 0.0, d)
        assert rho * G_MPS2 * vol == pytest.approx(mass * G_MPS2, rel=1e-9)
        assert awp == pytest.approx(p.hull.length_m * p.hull.beam_m, rel=1e-9)


POSES = [  # roll, pitch, water height above the CG
    (0.0, 0.0, 0.2), (0.12, 0.0, 0.3), (0.0, 0.26, -0.4), (0.35, -0.1, 0.1),
    (-0.5, 0.2, 0.6), (0.05, 0.4, -1.0), (1e-6, 2e-5, 0.15), (0.7, 0.0, 0.4),
]


@pytest.mark.parametrize(('roll', 'pitch', 'd'), POSES)
def test_buoyancy_equals_rho_g_V_of_independent_volume_at_heel_and_trim(
        roll: float, pitch: float, d: float) -> None:
    p = SimParams()  # main hull + four side bodies
    boxes = hull.vehicle_boxes(p)
    rho = p.water.density_kg_m3
    vol, cob, _ = hull.immersion(boxes, roll, pitch, d)
    v_truth, c_truth = _truth(boxes, roll, pitch, d)
    assert v_truth > 0.5
    assert abs(rho * G_MPS2 * vol - rho * G_MPS2 * v_truth) / (rho * G_MPS2 * v_truth) < 0.005
    assert np.allclose(cob, c_truth, atol=0.01)


def test_waterplane_area_is_derivative_of_volume_and_continuous_through_level() -> None:
    boxes = hull.vehicle_boxes(SimParams())
    for roll, pitch in ((0.0, 0.0), (0.2, 0.1), (0.0, 0.3)):
        h = 1e-6
        fd = (hull.immersion(boxes, roll, pitch, 0.2 + h)[0]
              - hull.immersion(boxes, roll, pitch, 0.2 - h)[0]) / (2 * h)
        assert hull.immersion(boxes, roll, pitch, 0.2)[2] == pytest.approx(fd, rel=1e-6)
    # no jump at exactly zero trim/heel (degenerate axes handled by their limits)
    a = hull.immersion(boxes, 0.0, 0.0, 0.2)
    b = hull.immersion(boxes, 0.0, 3e-5, 0.2)
    c = hull.immersion(boxes, 2e-5, 3e-5, 0.2)
    assert abs(a[0] - b[0]) < 1e-6 and abs(b[0] - c[0]) < 1e-6
    assert abs(a[1][0] - b[1][0]) < 1e-3  # BM_L x 3e-5 rad ~ 1.2e-4 m, no jump


def test_dry_and_submerged_limits() -> None:
    boxes = hull.vehicle_boxes(SimParams())
    assert hull.immersion(boxes, 0.1, 0.1, -10.0)[0] == 0.0
    total = sum(b.volume_m3 for b in boxes)
    assert hull.immersion(boxes, 0.1, 0.1, 10.0)[0] == pytest.approx(total, rel=1e-12)
