"""Seeing the scene from the two calibrated static views, as a real cell would, without truth.

``cell``: what is known about the cell at set-up (surfaces, reach, the empty cell's images);
``masks``: what changed against the empty cell, and which object's colours it has;
``hull``: where in 3-D the two silhouettes agree (a voxel visual hull);
``estimator``: per object role, where it is, which location that is, whether it stands;
``viz``: the estimate drawn over both views.
"""
