"""The paper's Table 1, reproduced (DESIGN.md section 2).

With d = 20 mm and cables at 90/210/330 deg, the paper's "Position Error" column is the
distance between the PCC tip and the straight-backbone point (0, 0, l): the paper's "Tip
position" column is the straight pose, not the model's tip. Row 4 uses L3 = 80 mm as in the
paper's text (its table prints 85, a typo: the table's own straight z, 81.67 mm, is the mean
of 70, 95 and 80, and 85 would give a distance of 29.83 mm, not 29.23).
"""

import numpy as np
from numpy.testing import assert_allclose
import pytest

from cdsm_ros.kinematics.cables import CableGeometry
from cdsm_ros.kinematics.model import RobotModel
from cdsm_ros.kinematics.paper import PAPER_MEAN_ERROR_MM, PAPER_TABLE_1, table_1

# cables [mm], l [mm], bend [deg], PCC tip [mm], distance to (0, 0, l) [mm]
GOLDEN = [
    ((90, 70, 85), 81.67, 34.43, (-17.16, -16.51, 76.84), 24.29),
    ((80, 85, 90), 85.00, 16.54, (-6.09, 10.55, 83.82), 12.24),
    ((75, 90, 85), 83.33, 25.27, (5.92, 17.08, 80.66), 18.27),
    ((70, 95, 80), 81.67, 41.62, (16.92, 22.79, 74.67), 29.23),
]


@pytest.mark.parametrize('cables, arc, bend, tip, distance', GOLDEN)
def test_row(cables, arc, bend, tip, distance):
    model = RobotModel(CableGeometry.paper(0.020), ['a', 'b', 'c'])
    result = model.forward(np.array(cables) * 1e-3, backbone=False)
    p = result.tip[:3, 3] * 1e3
    straight = np.array([0.0, 0.0, result.config.arc_length[0] * 1e3])
    assert_allclose(result.config.arc_length[0] * 1e3, arc, atol=0.005)
    assert_allclose(np.degrees(result.config.bend_angle[0]), bend, atol=0.005)
    assert_allclose(p, tip, atol=0.005)
    assert_allclose(np.linalg.norm(p - straight), distance, atol=0.005)


def test_table_function_and_mean():
    rows = table_1()
    assert [r['cables_mm'] for r in rows] == [list(c) for c, *_ in GOLDEN]
    assert_allclose([r['distance_mm'] for r in rows], [g[-1] for g in GOLDEN], atol=0.005)
    assert_allclose([r['paper_error_mm'] for r in rows], [g[-1] for g in GOLDEN])
    mean = np.mean([r['distance_mm'] for r in rows])
    assert round(mean, 2) == PAPER_MEAN_ERROR_MM == 21.01
    assert len(PAPER_TABLE_1) == 4


def test_row_4_typo():
    model = RobotModel(CableGeometry.paper(0.020), ['a', 'b', 'c'])
    result = model.forward(np.array([70, 95, 85]) * 1e-3, backbone=False)
    p = result.tip[:3, 3] * 1e3
    d = np.linalg.norm(p - [0, 0, result.config.arc_length[0] * 1e3])
    assert round(d, 2) == 29.83            # the printed 85 does not give the paper's 29.23
    assert round(np.mean([70, 95, 80]), 2) == 81.67      # the table's z for row 4
