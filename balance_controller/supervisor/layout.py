"""Where the supervisor's cycle reads its inputs: canonical joint and cell indices, the edges.

Indices in JOINT_NAMES / CELL_NAMES order, and the paper's plane signs (the plane's theta
and tau from its two ankles: `biped_common.joints.PLANE_SIGN`).
"""

from __future__ import annotations

from biped_common.joints import CELL_NAMES, JOINT_NAMES, PLANE_SIGN

N_JOINTS = len(JOINT_NAMES)
N_CELLS = len(CELL_NAMES)
#: Canonical joint indices (JOINT_NAMES order).
LEFT_ROLL, RIGHT_ROLL, LEFT_PITCH, RIGHT_PITCH, LEG_SWING, LATERAL_SWAY = (
    JOINT_NAMES.index(n) for n in (
        'left_ankle_roll', 'right_ankle_roll', 'left_ankle_pitch', 'right_ankle_pitch',
        'leg_swing', 'lateral_sway'))
ANKLES = (LEFT_ROLL, RIGHT_ROLL, LEFT_PITCH, RIGHT_PITCH)
#: Paper theta and tau of a plane from its ankles (model.joints: plane_angle_rad,
#: joint_torques_nm).
SIGN_SAGITTAL = PLANE_SIGN['sagittal']
SIGN_FRONTAL = PLANE_SIGN['frontal']
#: The support edges: (name, cell indices). Sagittal heel/toe = all rear/front cells;
#: frontal: the left edge is the left foot's left cells, the right edge the right foot's
#: right cells (the outer edges of the double support, the paper's F_T/F_H of that plane).
SUPPORT_EDGES: tuple[tuple[str, tuple[int, ...]], ...] = tuple(
    (label, tuple(i for i, c in enumerate(CELL_NAMES) if pick(c))) for label, pick in (
        ('heel', lambda c: '_rear_' in c),
        ('toe', lambda c: '_front_' in c),
        ('left edge', lambda c: c.startswith('left_') and c.endswith('_left')),
        ('right edge', lambda c: c.startswith('right_') and c.endswith('_right')),
    ))
#: The same cells as plain indices, for the per-cycle sums (heel, toe: 4 cells; the side
#: edges: 2).
HEEL_CELLS, TOE_CELLS, LEFT_EDGE_CELLS, RIGHT_EDGE_CELLS = (
    cells for _, cells in SUPPORT_EDGES)
