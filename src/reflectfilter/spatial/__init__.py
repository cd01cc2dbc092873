"""Spatial primitives shared by the pre- and the post-filter: planes and rectangles, the
vision cone, neighbour searches on cell grids, voxel grids."""
