"""The local east/north frame around a fixed origin (home), with pymap3d's ENU conversions.

Planning happens in this flat frame; pymap3d keeps the conversion within metres over a 100 km box,
where a flat-earth projection with a fixed cos(latitude) would be off by hundreds. A tangent plane
cannot hold the whole earth: a point on the far side projects onto a point near the origin (the
antipode onto the origin itself). :data:`MAX_RANGE_M` bounds the frame: farther points are NaN, so
that nothing far away can pass for something near.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pymap3d
from numpy.typing import ArrayLike

EARTH_RADIUS_M = 6_371_008.8
#: beyond this great-circle distance from the origin the frame gives NaN (the bridge's planning
#: area, ``limits.area_km``, is smaller still)
MAX_RANGE_M = 2_000_000.0


def great_circle_m(lat1: ArrayLike, lon1: ArrayLike, lat2: ArrayLike, lon2: ArrayLike) -> np.ndarray:
    """Haversine distance on a sphere of the earth's mean radius (0.5 % of the ellipsoid's)."""
    p1, p2 = np.radians(lat1), np.radians(lat2)
    dp, dl = p2 - p1, np.radians(np.asarray(lon2, dtype=float) - np.asarray(lon1, dtype=float))
    h = np.sin(dp / 2) ** 2 + np.cos(p1) * np.cos(p2) * np.sin(dl / 2) ** 2
    return np.asarray(2 * EARTH_RADIUS_M * np.arcsin(np.sqrt(np.clip(h, 0.0, 1.0))), dtype=float)


@dataclass(frozen=True)
class LocalFrame:
    """East/north metres in the tangent plane at ``lat_deg, lon_deg, alt_m`` (WGS-84)."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0

    def to_enu(self, lat_deg: ArrayLike, lon_deg: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """(east_m, north_m): points at the origin's altitude, projected onto the tangent plane
        (NaN for points farther than :data:`MAX_RANGE_M`)."""
        e, n, _ = pymap3d.geodetic2enu(lat_deg, lon_deg, self.alt_m, self.lat_deg, self.lon_deg, self.alt_m)
        far = self.distance_m(lat_deg, lon_deg) > MAX_RANGE_M
        e, n = np.asarray(e, dtype=float), np.asarray(n, dtype=float)
        return np.where(far, np.nan, e), np.where(far, np.nan, n)

    def distance_m(self, lat_deg: ArrayLike, lon_deg: ArrayLike) -> np.ndarray:
        """Great-circle distance from the origin."""
        return great_circle_m(self.lat_deg, self.lon_deg, lat_deg, lon_deg)

    def point_en(self, lat_deg: float, lon_deg: float) -> np.ndarray:
        """One point as an (east_m, north_m) array of shape (2,)."""
        e, n = self.to_enu(lat_deg, lon_deg)
        return np.array([float(e), float(n)])

    def to_geodetic(self, east_m: ArrayLike, north_m: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """(lat_deg, lon_deg) whose :meth:`to_enu` is (east_m, north_m).

        A tangent-plane point lies above the surface (785 m at 100 km): started from the drop of a
        sphere of the earth's mean radius, d^2 / 2R, one fixed-point correction makes the pair exact
        to a millimetre (the drop alone leaves centimetres: the ellipsoid is no sphere).
        """
        e_goal = np.asarray(east_m, dtype=float)
        n_goal = np.asarray(north_m, dtype=float)
        down = -(e_goal**2 + n_goal**2) / (2.0 * (EARTH_RADIUS_M + self.alt_m))
        lat, lon, _ = pymap3d.enu2geodetic(e_goal, n_goal, down, self.lat_deg, self.lon_deg, self.alt_m)
        e_got, n_got = self.to_enu(lat, lon)
        e, n = e_goal + (e_goal - e_got), n_goal + (n_goal - n_got)
        lat, lon, _ = pymap3d.enu2geodetic(e, n, down, self.lat_deg, self.lon_deg, self.alt_m)
        return np.asarray(lat, dtype=float), np.asarray(lon, dtype=float)
