"""Where the sun is: a compass direction and elevation, or the time of day at a latitude and date.

World axes: north is -Z, east is +X, up is +Y (so east x up = south = +Z).
Azimuths are compass bearings in degrees, clockwise from north (90 = east).
:func:`solar_direction` takes local *solar* time (noon = the sun due south
in the northern hemisphere), the latitude in degrees and the date as
``MM-DD``; the declination is Spencer's (1971) series, good to about
0.03 degrees, and the hour angle is 15 degrees an hour from noon. No
refraction, no equation of time (the time is solar, not clock time). A sun
below the horizon is returned as it is: :class:`~engine.render.lighting.Sunlight`
fades its direct light out there (night, no direct sun).
"""

from __future__ import annotations

import datetime as _dt
import math
import re

import numpy as np

from engine.errors import InvalidValueError

DEFAULT_LATITUDE = 48.85  # Paris
DEFAULT_DATE = "06-21"


def direction_from_angles(azimuth: float, elevation: float) -> np.ndarray:
    """Unit vector (3,) towards the sun from a compass azimuth and an elevation, degrees."""
    for name, value in (("azimuth", azimuth), ("elevation", elevation)):
        if not math.isfinite(value):
            raise InvalidValueError(f"sun {name} must be finite, got {value}")
    if not -90.0 <= elevation <= 90.0:
        raise InvalidValueError(f"sun elevation must be within -90..90 degrees, got {elevation}")
    az, el = math.radians(azimuth), math.radians(elevation)
    return np.array([math.sin(az) * math.cos(el), math.sin(el), -math.cos(az) * math.cos(el)])


def angles_of(direction: np.ndarray) -> tuple[float, float]:
    """(compass azimuth, elevation) in degrees of a direction towards the sun (the inverse of the above)."""
    d = np.asarray(direction, np.float64)
    d = d / np.linalg.norm(d)
    azimuth = math.degrees(math.atan2(d[0], -d[2])) % 360.0
    return azimuth, math.degrees(math.asin(float(np.clip(d[1], -1.0, 1.0))))


def parse_angles(text: str) -> tuple[float, float]:
    """``"AZ,EL"`` in degrees -> (azimuth, elevation); a clear error for anything else."""
    parts = str(text).split(",")
    try:
        azimuth, elevation = (float(p) for p in parts)
    except ValueError:
        raise InvalidValueError(f"--sun takes AZ,EL in degrees (e.g. 250,12), got {text!r}") from None
    direction_from_angles(azimuth, elevation)  # validates
    return azimuth, elevation


def parse_time(text: str) -> float:
    """``"HH:MM"`` -> hours (float) in [0, 24]."""
    match = re.fullmatch(r"\s*(\d{1,2}):(\d{2})\s*", str(text))
    if not match or int(match.group(2)) >= 60 or int(match.group(1)) * 60 + int(match.group(2)) > 24 * 60:
        raise InvalidValueError(f"--sun-time takes HH:MM of local solar time (00:00..24:00), got {text!r}")
    return int(match.group(1)) + int(match.group(2)) / 60.0


def day_of_year(date: str) -> int:
    """``"MM-DD"`` -> day of the year 1..365 (a non-leap year; 02-29 is refused)."""
    match = re.fullmatch(r"\s*(\d{1,2})-(\d{1,2})\s*", str(date))
    try:
        if not match:
            raise ValueError
        day = _dt.date(2001, int(match.group(1)), int(match.group(2)))
    except ValueError:
        raise InvalidValueError(f"--date takes MM-DD (e.g. 06-21), got {date!r}") from None
    return day.timetuple().tm_yday


def declination(day: int, hours: float = 12.0) -> float:
    """The sun's declination in radians on ``day`` (1..365) at ``hours`` (Spencer 1971)."""
    g = 2.0 * math.pi / 365.0 * (day - 1 + (hours - 12.0) / 24.0)
    return (0.006918 - 0.399912 * math.cos(g) + 0.070257 * math.sin(g) - 0.006758 * math.cos(2 * g)
            + 0.000907 * math.sin(2 * g) - 0.002697 * math.cos(3 * g) + 0.00148 * math.sin(3 * g))


def solar_direction(hours: float, latitude: float = DEFAULT_LATITUDE, date: str = DEFAULT_DATE) -> np.ndarray:
    """Unit vector (3,) towards the sun at local solar time ``hours`` (0..24), latitude in degrees, ``MM-DD``."""
    if not (math.isfinite(hours) and 0.0 <= hours <= 24.0):
        raise InvalidValueError(f"solar time must be within 0..24 h, got {hours}")
    if not (math.isfinite(latitude) and -90.0 <= latitude <= 90.0):
        raise InvalidValueError(f"latitude must be within -90..90 degrees, got {latitude}")
    delta = declination(day_of_year(date), hours)
    phi, hour_angle = math.radians(latitude), math.radians(15.0 * (hours - 12.0))
    east = -math.cos(delta) * math.sin(hour_angle)
    north = math.sin(delta) * math.cos(phi) - math.cos(delta) * math.cos(hour_angle) * math.sin(phi)
    up = math.sin(delta) * math.sin(phi) + math.cos(delta) * math.cos(hour_angle) * math.cos(phi)
    d = np.array([east, up, -north])
    return d / np.linalg.norm(d)
