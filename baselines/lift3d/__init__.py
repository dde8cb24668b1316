"""3D body pose by retrieval (thesis ch. 8): a MoCap library (CMU BVH or synthetic motions), normalised
and projected from 120 virtual cameras, kd-tree kNN on 2D poses, camera fit by trust-region least
squares, and a pose fit near the retrieved poses in their PCA space."""
