"""Hand model of the synthetic generator and the default bone-length prior.

Bones are numbered 1..20 by their child keypoint (``evaluator.pose3d.skeletons.HAND_PARENTS``):
bone j joins keypoint j to its parent. Lengths are round values of adult hand dimensions (mm);
the generator draws each hand's lengths around them with mean exactly these values, so they are
also the built-in mean bone-length prior of the reconstruction.
"""

from __future__ import annotations

import numpy as np

# Mean bone lengths (mm), bone order 1..20: thumb root->CMC, CMC->MCP, MCP->IP, IP->tip; then
# index, middle, ring, little: root->MCP (metacarpal), MCP->PIP, PIP->DIP, DIP->tip.
MEAN_BONE_LENGTHS = np.array(
    [
        30.0, 45.0, 32.0, 26.0,  # thumb
        75.0, 40.0, 23.0, 20.0,  # index (bone 5, root->index MCP, is the normalisation bone)
        72.0, 45.0, 27.0, 21.0,  # middle
        67.0, 42.0, 26.0, 21.0,  # ring
        62.0, 33.0, 19.0, 19.0,  # little
    ]
)

# Direction of each finger's metacarpal in the palm plane, degrees from the middle axis (+y)
# towards the thumb (+x), for a right hand; the thumb CMC sits further round.
METACARPAL_ANGLES_DEG = np.array([48.0, 12.0, 2.0, -9.0, -20.0])  # thumb (root->CMC), index..little

# Joint limits (degrees): flexion bends a finger towards the palm (-z), abduction spreads it in
# the palm plane. The DIP follows the PIP (about 2/3 of it), as tendons couple them.
FINGER_MCP_FLEXION = (-10.0, 90.0)
FINGER_MCP_ABDUCTION = (-15.0, 15.0)
FINGER_PIP_FLEXION = (0.0, 110.0)
FINGER_DIP_FLEXION = (0.0, 80.0)
THUMB_METACARPAL_IN_PLANE = (20.0, 60.0)  # direction of CMC->MCP in the palm plane from +y
THUMB_METACARPAL_PALMAR = (10.0, 55.0)  # and out of the palm plane towards the palm
THUMB_MCP_FLEXION = (0.0, 60.0)
THUMB_IP_FLEXION = (-10.0, 80.0)

HAND_SIZE_RANGE = (0.85, 1.15)  # per-hand uniform scale, mean 1
BONE_JITTER = 0.04  # per-bone relative standard deviation (zero-mean)
