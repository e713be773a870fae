"""Plain reference of wall avoidance, for tests: shapely distances instead of the segment grid.

Valid for agents at least their radius from every wall (then "the sweep
is clear" is "the path is at least r from the walls").
"""

from __future__ import annotations

import math

import numpy as np
import shapely


def avoid_walls(position, bearing, speed, radius, segments, dt, turn_step, turns, probe, look_ahead):
    """Returns the planned step (n, 3) float32."""
    walls = shapely.multilinestrings([[(a, b), (c, d)] for a, b, c, d in segments])
    step = np.zeros((len(position), 3), np.float32)
    for r in range(len(position)):
        x, z = float(position[r, 0]), float(position[r, 2])
        distance = max(float(speed[r]) * dt, 0.0)
        if distance == 0.0:
            continue
        ahead = distance + (look_ahead - 1) * max(distance, probe)
        for sweep in (ahead, distance):
            for t in range(turns):
                k = (t + 1) // 2
                angle = float(bearing[r]) + (k * turn_step if t % 2 == 1 else -k * turn_step)
                path = shapely.LineString([(x, z), (x + sweep * math.sin(angle), z + sweep * math.cos(angle))])
                if shapely.distance(path, walls) >= float(radius[r]):
                    step[r] = (distance * math.sin(angle), 0.0, distance * math.cos(angle))
                    break
            else:
                continue
            break
    return step
