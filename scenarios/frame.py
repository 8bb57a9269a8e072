"""The local frame: WGS84 lon/lat <-> metres on a conformal transverse-Mercator projection.

SPEC.md "The local frame": PROJ ``+proj=tmerc +lat_0=LAT +lon_0=LON +k=1 +x_0=0 +y_0=0
+ellps=WGS84`` centred at the scenario origin; x east, y north, metres. Transverse Mercator is
conformal, so angles between directions measured on the map are the true ones; a compass
bearing measured on the map is off by the grid's meridian convergence (zero on the central
meridian, a fraction of a degree across a corridor), which :func:`meridian_convergence_deg` gives.

Every function takes its origin explicitly; there is no module state but a memo of the
(immutable) pyproj transformers.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from pyproj import Proj, Transformer

LonLat = tuple[float, float]
EARTH_RADIUS_M = 6_371_008.8  # the IUGG mean radius (Moritz, "Geodetic Reference System 1980")


def tmerc_proj_string(origin_lonlat: LonLat) -> str:
    """The PROJ string of the local frame centred at ``origin_lonlat`` = (lon_deg, lat_deg)."""
    lon0, lat0 = origin_lonlat
    return f"+proj=tmerc +lat_0={lat0!r} +lon_0={lon0!r} +k=1 +x_0=0 +y_0=0 +ellps=WGS84"


@lru_cache(maxsize=32)
def _transformer(origin_lonlat: LonLat) -> Transformer:
    """WGS84 lon/lat (degrees) -> the local frame: the very pipeline PROJ's
    ``Transformer.from_crs("EPSG:4326", tmerc_proj_string(origin), always_xy=True)`` builds
    (degrees to radians, then tmerc on the same ellipsoid: no datum step), given as a pipeline
    so that PROJ skips its CRS database lookup (25 ms, on every command that reads a
    scenario); tests/test_startup.py holds the two to the same steps and results."""
    return Transformer.from_pipeline(
        "+proj=pipeline +step +proj=unitconvert +xy_in=deg +xy_out=rad"
        f" +step {tmerc_proj_string(origin_lonlat)}"
    )


@lru_cache(maxsize=32)
def _proj(origin_lonlat: LonLat) -> Proj:
    return Proj(tmerc_proj_string(origin_lonlat))


def meridian_convergence_deg(x_m: float, y_m: float, origin_lonlat: LonLat) -> float:
    """The grid's meridian convergence at local (x_m, y_m), degrees.

    Grid north lies this far clockwise of true north there (positive east of the central
    meridian in the northern hemisphere), so a true bearing is the grid bearing plus this.
    PROJ's scale-factor analysis (``Proj.get_factors``); checked against ``pyproj.Geod``
    azimuths in tests/test_link.py.
    """
    lon, lat = local_to_lonlat(x_m, y_m, origin_lonlat)
    return float(_proj(origin_lonlat).get_factors(float(lon), float(lat)).meridian_convergence)


def scale_error_at(x_m: ArrayLike) -> NDArray[np.float64]:
    """How much the local frame stretches distances at easting ``x_m`` (metres from the origin's
    meridian): its point scale factor less one (0 on the meridian, growing east and west of it;
    the same in every direction, as the projection is conformal).

    Spherical transverse Mercator, ``k = cosh(x / R)`` (Snyder, "Map Projections: A Working
    Manual", USGS PP 1395, eqs. 8-2 and 8-7 combined: B = tanh(x / R), k = 1 / sqrt(1 - B^2)),
    within a fraction of a percent of the ellipsoid's ``k - 1`` (PROJ's ``get_factors`` gives
    that, but its first call costs 0.2 s, and every command reading a scenario would pay it).
    """
    return np.cosh(np.asarray(x_m, dtype=float) / EARTH_RADIUS_M) - 1.0


def lonlat_to_local(
    lon_deg: ArrayLike, lat_deg: ArrayLike, origin_lonlat: LonLat
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """WGS84 (lon_deg, lat_deg) -> local (x_m east, y_m north) about ``origin_lonlat``."""
    x, y = _transformer(origin_lonlat).transform(
        np.asarray(lon_deg, dtype=float), np.asarray(lat_deg, dtype=float)
    )
    return np.asarray(x, dtype=float), np.asarray(y, dtype=float)


def local_to_lonlat(
    x_m: ArrayLike, y_m: ArrayLike, origin_lonlat: LonLat
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Local (x_m east, y_m north) about ``origin_lonlat`` -> WGS84 (lon_deg, lat_deg)."""
    lon, lat = _transformer(origin_lonlat).transform(
        np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float), direction="INVERSE"
    )
    return np.asarray(lon, dtype=float), np.asarray(lat, dtype=float)


def geometry_lonlat_to_local(geom: shapely.Geometry, origin_lonlat: LonLat) -> shapely.Geometry:
    """A shapely geometry in lon/lat -> the same geometry in the local frame (vertex-wise)."""

    def project(coords: NDArray[np.float64]) -> NDArray[np.float64]:
        x, y = lonlat_to_local(coords[:, 0], coords[:, 1], origin_lonlat)
        return np.column_stack([x, y])

    return shapely.transform(geom, project)


def geometry_local_to_lonlat(geom: shapely.Geometry, origin_lonlat: LonLat) -> shapely.Geometry:
    """A shapely geometry in the local frame -> the same geometry in lon/lat (vertex-wise)."""

    def unproject(coords: NDArray[np.float64]) -> NDArray[np.float64]:
        lon, lat = local_to_lonlat(coords[:, 0], coords[:, 1], origin_lonlat)
        return np.column_stack([lon, lat])

    return shapely.transform(geom, unproject)
