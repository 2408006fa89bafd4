"""The seed paper's Table 1, as data, and its reproduction with the PCC model.

With d = 20 mm and the cables at 90/210/330 deg (not given in the paper's text, found by
fitting), the paper's "Position Error" is the distance between the PCC tip and the
straight-backbone point (0, 0, l); its "Tip position" column is that straight point.
"""

from __future__ import annotations

from typing import Dict, List, Optional

import numpy as np

from cdsm_ros.kinematics.cables import CableGeometry
from cdsm_ros.kinematics.model import RobotModel

#: The paper's four cable sets [mm] and its "Position Error" [mm]. Row 4 is [70, 95, 80] as
#: in the paper's text; its table prints 85 for L3, a typo.
PAPER_TABLE_1 = (
    ((90.0, 70.0, 85.0), 24.29),
    ((80.0, 85.0, 90.0), 12.24),
    ((75.0, 90.0, 85.0), 18.27),
    ((70.0, 95.0, 80.0), 29.23),
)
#: The paper's headline "average error" [mm].
PAPER_MEAN_ERROR_MM = 21.01
#: The cable offset that reproduces the table [m].
PAPER_CABLE_OFFSET = 0.020


def table_1(model: Optional[RobotModel] = None) -> List[Dict[str, object]]:
    """Reproduce Table 1: per cable set, the PCC tip and its distance from (0, 0, l).

    Parameters
    ----------
    model : RobotModel, optional
        Default: the paper's robot (one section, d = 20 mm).

    Returns
    -------
    list of dict
        Per row: ``cables_mm``, ``arc_length_mm``, ``bend_angle_deg``, ``bending_plane_deg``,
        ``tip_mm`` (x, y, z), ``straight_mm`` (0, 0, l), ``distance_mm``, ``paper_error_mm``.
    """
    model = model or RobotModel(CableGeometry.paper(PAPER_CABLE_OFFSET),
                                ['cable_1', 'cable_2', 'cable_3'])
    cables = np.array([c for c, _ in PAPER_TABLE_1])
    result = model.forward(cables * 1e-3, backbone=False)
    rows = []
    for i, (lengths, paper_error) in enumerate(PAPER_TABLE_1):
        tip = result.tip[i, :3, 3] * 1e3
        arc = float(result.config.arc_length[i, 0] * 1e3)
        straight = np.array([0.0, 0.0, arc])
        rows.append({
            'cables_mm': [float(v) for v in lengths],
            'arc_length_mm': arc,
            'bend_angle_deg': float(np.degrees(result.config.bend_angle[i, 0])),
            'bending_plane_deg': float(np.degrees(result.config.bending_plane[i, 0])),
            'tip_mm': tip.tolist(),
            'straight_mm': straight.tolist(),
            'distance_mm': float(np.linalg.norm(tip - straight)),
            'paper_error_mm': paper_error,
        })
    return rows
