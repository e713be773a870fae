"""Cities: footprints with heights or a mesh, the heightmap, walkable cells."""
