"""One shared local frame: WGS-84 latitude/longitude/altitude <-> ENU metres around an origin.

MAVLink's LOCAL_NED frames differ per vehicle (each has its own EKF origin), so every position
the fleet uses comes from GLOBAL_POSITION_INT (lat, lon) and is converted here, with PROJ
(pyproj): geodetic -> Earth-centred Cartesian -> topocentric (east, north, up) at the origin.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pyproj import Transformer


@dataclass(frozen=True)
class LocalFrame:
    """ENU metres around (lat, lon, alt): latitude and longitude in degrees, alt in m (WGS-84)."""

    lat: float
    lon: float
    alt: float = 0.0
    _transformer: Transformer = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not (-90.0 <= self.lat <= 90.0 and -180.0 <= self.lon <= 180.0):
            raise ValueError(f"origin out of range: lat {self.lat}, lon {self.lon}")
        pipeline = (
            "+proj=pipeline +step +proj=cart +ellps=WGS84 "
            f"+step +proj=topocentric +ellps=WGS84 +lat_0={self.lat!r} +lon_0={self.lon!r} +h_0={self.alt!r}"
        )
        object.__setattr__(self, "_transformer", Transformer.from_pipeline(pipeline))

    def to_enu(
        self, lat: ArrayLike, lon: ArrayLike, alt: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """East, north, up (m) of points given in degrees and metres."""
        e, n, u = self._transformer.transform(np.asarray(lon, float), np.asarray(lat, float), np.asarray(alt, float))
        return np.asarray(e), np.asarray(n), np.asarray(u)

    def to_geodetic(
        self, east: ArrayLike, north: ArrayLike, up: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Latitude, longitude (degrees) and altitude (m) of ENU points."""
        lon, lat, alt = self._transformer.transform(
            np.asarray(east, float), np.asarray(north, float), np.asarray(up, float), direction="INVERSE"
        )
        return np.asarray(lat), np.asarray(lon), np.asarray(alt)
