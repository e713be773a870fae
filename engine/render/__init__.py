"""Rendering with moderngl: camera, palettes, city, impostor and polygon crowds."""
