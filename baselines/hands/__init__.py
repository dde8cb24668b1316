"""2.5D hand pose baseline (thesis ch. 9): exact 3D reconstruction from 2D keypoints and scale-normalised
root-relative depths, plus the synthetic hand generator it is tested and benchmarked on."""
