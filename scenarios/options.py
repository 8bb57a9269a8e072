"""The scenario format's choices and bounds: its enums and sanity limits.

Standard library only, so that the command line's parser can offer ``--algorithm`` choices and
check a ``--wind`` without loading the geometry stack (``fitl --help`` starts fast);
:mod:`scenarios.model` builds on them and re-exports them.
"""

from __future__ import annotations

from enum import Enum

MAX_ALTITUDE_M = 20_000.0  # a sanity bound: typos such as 150000 for 150 are refused
MAX_WIND_MPS = 100.0  # stronger than any hurricane's sustained wind
MAX_VALIDATION_CASES = 100_000  # a sweep larger than this is a typo, not a campaign
MAX_RATE_HZ = 1000.0  # JSBSim steps; its aircraft are tuned for ~120 Hz
MAX_LOG_RATE_HZ = 100.0  # log samples a second: ~10 MB a flight-hour at the default 10
MAX_SEED = 2**31 - 1  # JSBSim's random seed is a C int


class Crs(Enum):
    """How coordinates are written in the scenario file (and its GeoJSON files)."""

    WGS84 = "EPSG:4326"  # [lon, lat] degrees
    LOCAL = "local"  # [x east, y north] metres from `origin`


class AltitudeRef(Enum):
    """What the scenario's altitudes are measured from."""

    MSL = "msl"  # mean sea level
    AGL = "agl"  # the ground under the aircraft ([terrain]; flat at 0 m MSL without it)


class RadioModel(Enum):
    FREE_SPACE = "free-space"  # ITU-R P.525
    LOG_DISTANCE = "log-distance"  # d0 = 1 m, exponent `pathloss_exponent`
    RMA_AV = "3gpp-rma-av"  # 3GPP TR 36.777 Annex B, RMa-AV LOS


class Turbulence(Enum):
    """Severities of JSBSim's Milspec/Tustin turbulence model."""

    NONE = "none"
    LIGHT = "light"
    MODERATE = "moderate"
    SEVERE = "severe"


class Algorithm(Enum):
    """Route planners; `planner` registers one implementation per member."""

    ASTAR = "astar"  # 8-connected A*
    THETA = "theta"  # basic Theta*, no turn limit
    CONSTRAINED_THETA = "constrained-theta"  # the seed's angle-constrained Theta*
    BRUTEFORCE = "bruteforce"  # the seed's iterative baseline
