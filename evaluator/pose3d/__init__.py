"""3D tasks: body-3d (3D human pose, mm, camera coordinates) and hand-3d (21 keypoints, 2D/3D/2.5D).

``formats`` reads and validates the JSON files, ``metrics`` holds the array-level definitions
(MPJPE, Procrustes, PCK/AUC, EPE), ``evaluate`` turns files into the result dictionaries.
"""
