"""Obstacles from a depth camera's point clouds: to the world, crop, self-filter, voxel grid,
clusters, shapes, tracks (``pipeline.CloudObstacles``)."""
