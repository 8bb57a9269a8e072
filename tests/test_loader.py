"""The scenario loader: defaults, GeoJSON references, round trips, and refusing bad input."""

from __future__ import annotations

import contextlib
import json
import math
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from scenarios import (
    Algorithm,
    Crs,
    RadioModel,
    ScenarioError,
    Turbulence,
    load_scenario,
    parse_scenario,
)

from .conftest import BASE_TOML

ZONES = json.dumps(
    {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "properties": {"name": "quarry"},
                "geometry": {
                    "type": "Polygon",
                    "coordinates": [
                        [[10.02, 49.997], [10.022, 49.997], [10.022, 49.998], [10.02, 49.997]]
                    ],
                },
            },
            {
                "type": "Feature",
                "properties": {},
                "geometry": {
                    "type": "MultiPolygon",
                    "coordinates": [
                        [[[10.01, 49.997], [10.011, 49.997], [10.011, 49.998], [10.01, 49.997]]],
                        [[[10.03, 49.997], [10.031, 49.997], [10.031, 49.998], [10.03, 49.997]]],
                    ],
                },
            },
        ],
    }
)
LINE = json.dumps(
    {
        "type": "Feature",
        "properties": {},
        "geometry": {"type": "LineString", "coordinates": [[10.0, 50.0], [10.05, 50.0]]},
    }
)
POLYGON_AS_LINE = json.dumps(
    {
        "type": "Polygon",
        "coordinates": [[[10.0, 50.0], [10.05, 50.0], [10.05, 50.01], [10.0, 50.0]]],
    }
)


def test_defaults_are_filled_in(write_scenario) -> None:
    s = load_scenario(write_scenario())
    assert s.crs is Crs.WGS84
    assert s.origin == (10.0, 50.0)  # the first infrastructure vertex
    assert s.mission.altitude_m == 150 and s.mission.airspeed_mps == 30
    assert s.aircraft.max_turn_deg == 30 and s.aircraft.min_leg_m == 200
    assert s.radio.model is RadioModel.LOG_DISTANCE and s.radio.frequency_mhz == 2400
    assert s.storage.capacity_mb == 2000 and s.storage.video_mbps == 8
    assert s.planner.algorithm is Algorithm.CONSTRAINED_THETA and s.planner.cell_m == 10
    assert s.sim.turbulence is Turbulence.NONE and s.sim.rate_hz == 120
    assert s.no_fly == () and s.base_stations == ()
    assert math.isclose(s.d_zero_m, 2000 * 8 / 8 * 30)


def test_geojson_files_are_read_relative_to_the_scenario(write_scenario) -> None:
    text = (
        BASE_TOML.replace("line = [[10.0, 50.0], [10.05, 50.0]]", 'file = "line.geojson"')
        + '\n[[no_fly]]\nfile = "zones.geojson"\n'
    )
    s = load_scenario(write_scenario(text, line__geojson=LINE, zones__geojson=ZONES))
    assert math.isclose(s.infrastructure.line.length, 3584, rel_tol=0.01)
    assert [z.name for z in s.no_fly] == ["quarry", "zones-1-0", "zones-1-1"]
    assert all(z.polygon.area > 1000 for z in s.no_fly)


def test_a_multilinestring_file_is_joined_into_one_line(write_scenario) -> None:
    parts = {
        "type": "MultiLineString",
        "coordinates": [[[10.0, 50.0], [10.02, 50.0]], [[10.02, 50.0], [10.05, 50.0]]],
    }
    text = BASE_TOML.replace("line = [[10.0, 50.0], [10.05, 50.0]]", 'file = "m.geojson"')
    s = load_scenario(write_scenario(text, m__geojson=json.dumps(parts)))
    assert len(s.infrastructure.line.coords) == 3
    assert math.isclose(s.infrastructure.line.length, 3584, rel_tol=0.01)


@pytest.mark.parametrize("crs", ["EPSG:4326", "local"])
def test_to_dict_round_trips(write_scenario, crs: str) -> None:
    text = BASE_TOML + (
        '\n[[no_fly]]\nname = "z"\n'
        "polygon = [[10.02, 49.997], [10.022, 49.997], [10.022, 49.998]]\n"
        '\n[[base_station]]\nname = "b"\nposition = [10.03, 49.99]\nazimuth_deg = 10\n'
        "beamwidth_deg = 90\n"
    )
    s = load_scenario(write_scenario(text))
    if crs == "local":
        s = parse_scenario({**s.to_dict(), "crs": "local", **_local_geometry(s)})
    data = s.to_dict()
    json.dumps(data)  # plain data
    again = parse_scenario(data)
    assert again.to_dict().keys() == data.keys()
    assert again.infrastructure.line.equals_exact(s.infrastructure.line, 1e-6)
    assert again.no_fly[0].polygon.equals_exact(s.no_fly[0].polygon, 1e-6)
    assert again.base_stations[0].azimuth_deg == 10
    assert again.mission == s.mission or math.dist(again.mission.start, s.mission.start) < 1e-6
    if crs == "local":
        assert again == s  # no projection in between: exact


def _local_geometry(s) -> dict:
    return {
        "infrastructure": {
            "line": [list(c) for c in s.infrastructure.line.coords],
            "row_m": s.infrastructure.row_m,
            "dof_m": s.infrastructure.dof_m,
        },
        "mission": {"start": list(s.mission.start), "goal": list(s.mission.goal)},
        "no_fly": [
            {"name": z.name, "polygon": [list(c) for c in z.polygon.exterior.coords]}
            for z in s.no_fly
        ],
        "base_station": [
            {
                "name": b.name,
                "position": list(b.position),
                "azimuth_deg": b.azimuth_deg,
                "beamwidth_deg": b.beamwidth_deg,
            }
            for b in s.base_stations
        ],
    }


def _sub(old: str, new: str):
    def edit(text: str) -> str:
        assert old in text, old
        return text.replace(old, new, 1)

    return edit


def _add(extra: str):
    return lambda text: text + "\n" + extra + "\n"


RMA_AV = '\n[radio]\nmodel = "3gpp-rma-av"\n'
# (id, edit of the base file, side files, the field the message must name, a phrase it must say)
MALFORMED = [
    ("unknown-top-key", _add('nmae = "x"'), {}, "nmae", "unknown key"),
    ("unknown-section-key", _sub("[mission]", "[mission]\naltitude = 100"), {},
     "mission.altitude", "unknown key"),
    ("wrong-type", _sub("row_m = 50", 'row_m = "50"'), {}, "infrastructure.row_m",
     "must be a number"),
    ("bool-is-not-a-number", _sub("dof_m = 300", "dof_m = true"), {}, "infrastructure.dof_m",
     "must be a number"),
    ("longitude-out-of-range", _sub("[[10.0, 50.0], [10.05", "[[10.0, 50.0], [190.05"), {},
     "infrastructure.line[1]", "longitude"),
    ("latitude-out-of-range", _sub("start = [10.002, 49.9985]", "start = [10.002, 95.0]"), {},
     "mission.start", "latitude"),
    ("negative-speed", _sub("[mission]", "[mission]\nairspeed_mps = -3"), {},
     "mission.airspeed_mps", "> 0"),
    ("zero-capacity", _add("[storage]\ncapacity_mb = 0"), {}, "storage.capacity_mb", "> 0"),
    ("row-not-below-dof", _sub("row_m = 50", "row_m = 300"), {}, "infrastructure.row_m",
     "less than dof_m"),
    ("start-outside-corridor", _sub("start = [10.002, 49.9985]", "start = [10.002, 49.9999]"),
     {}, "mission.start", "outside the corridor"),
    ("goal-in-no-fly", _add('[[no_fly]]\nname = "zoo"\npolygon = [[10.047, 49.998], '
     "[10.049, 49.998], [10.049, 49.999], [10.047, 49.999]]"), {}, "mission.goal", "zoo"),
    ("self-intersecting-polygon", _add('[[no_fly]]\nname = "bow"\npolygon = [[10.02, 49.997], '
     "[10.03, 49.998], [10.03, 49.997], [10.02, 49.998]]"), {}, "no_fly[0].polygon",
     "Self-intersection"),
    ("missing-geojson", _sub("line = [[10.0, 50.0], [10.05, 50.0]]", 'file = "nope.geojson"'),
     {}, "infrastructure.file", "not found"),
    ("geojson-wrong-type", _sub("line = [[10.0, 50.0], [10.05, 50.0]]", 'file = "poly.geojson"'),
     {"poly__geojson": POLYGON_AS_LINE}, "infrastructure.file", "LineString"),
    ("geojson-not-json", _add('[[no_fly]]\nfile = "bad.geojson"'), {"bad__geojson": "{oops"},
     "no_fly[0].file", "not valid JSON"),
    ("unknown-aircraft", _sub('model = "c172x"', 'model = "c999"'), {}, "aircraft.model",
     "available: "),
    ("unknown-radio-model", _add('[radio]\nmodel = "two-ray"'), {}, "radio.model",
     "3gpp-rma-av"),
    ("altitude-outside-model-range",
     lambda t: t.replace("[mission]", "[mission]\naltitude_m = 500") + RMA_AV, {},
     "mission.altitude_m", "3gpp-rma-av"),
    ("missing-section", lambda t: t.split("[aircraft]")[0], {}, "aircraft", "is required"),
    ("missing-goal", _sub("goal = [10.048, 49.9985]", ""), {}, "mission.goal", "is required"),
    ("local-without-origin", _sub('crs = "EPSG:4326"', 'crs = "local"'), {}, "origin",
     "required"),
    ("unknown-crs", _sub('crs = "EPSG:4326"', 'crs = "EPSG:3857"'), {}, "crs", "local"),
    ("half-a-sector", _add('[[base_station]]\nname = "s"\nposition = [10.0, 49.99]\n'
     "azimuth_deg = 90"), {}, "base_station[0].beamwidth_deg", "both"),
    ("bad-turbulence", _add('[sim]\nturbulence = "extreme"'), {}, "sim.turbulence", "severe"),
    ("toml-syntax", _sub("row_m = 50", "row_m = = 50"), {}, "s.toml:6: invalid TOML", "column"),
    ("below-the-ground", _sub("[mission]", "[mission]\naltitude_m = -5"), {},
     "mission.altitude_m", "> 0"),
    ("wind-direction-not-a-compass", _add("[sim]\nwind_from_deg = 400"), {},
     "sim.wind_from_deg", "[0, 360]"),
    ("altitude-typo", _sub("[mission]", "[mission]\naltitude_m = 150000"), {},
     "mission.altitude_m", "at most"),
    ("one-point-line-file", _sub("line = [[10.0, 50.0], [10.05, 50.0]]", 'file = "p.geojson"'),
     {"p__geojson": json.dumps({"type": "LineString", "coordinates": [[10.0, 50.0]]})},
     "infrastructure.file", "invalid GeoJSON geometry"),
    ("nan-in-line-file", _sub("line = [[10.0, 50.0], [10.05, 50.0]]", 'file = "n.geojson"'),
     {"n__geojson": '{"type": "LineString", "coordinates": [[10.0, 50.0], [NaN, 50.0]]}'},
     "infrastructure.file", "non-finite"),
    ("empty-line-file", _sub("line = [[10.0, 50.0], [10.05, 50.0]]", 'file = "e.geojson"'),
     {"e__geojson": '{"type": "FeatureCollection", "features": []}'},
     "infrastructure.file", "contains no features"),
    ("line-too-short", _sub("line = [[10.0, 50.0], [10.05, 50.0]]", "line = [[10.0, 50.0]]"),
     {}, "infrastructure.line", "at least 2"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("edit", "files", "field", "phrase"),
    [pytest.param(*case[1:], id=case[0]) for case in MALFORMED],
)
def test_malformed_scenarios_are_refused_naming_the_field(
    write_scenario, edit, files, field, phrase
) -> None:
    path = write_scenario(edit(BASE_TOML), **files)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert message.startswith(str(path)), message
    assert field in message, message
    assert phrase in message, message
    assert "\n" not in message


def test_every_malformed_case_has_its_own_message(write_scenario, tmp_path: Path) -> None:
    messages = set()
    for _, edit, files, _, _ in MALFORMED:
        try:
            load_scenario(write_scenario(edit(BASE_TOML), **files))
        except ScenarioError as e:
            messages.add(str(e).replace(str(tmp_path), ""))
    assert len(messages) == len(MALFORMED)


def test_the_message_points_at_the_toml_line(write_scenario) -> None:
    path = write_scenario(BASE_TOML.replace("row_m = 50", 'row_m = "50"'))
    with pytest.raises(ScenarioError, match=r"s\.toml:6: infrastructure\.row_m"):
        load_scenario(path)


def test_unreadable_files_are_bad_input(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="file not found"):
        load_scenario(tmp_path / "missing.toml")
    with pytest.raises(ScenarioError, match="directory"):
        load_scenario(tmp_path)
    binary = tmp_path / "bin.toml"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ScenarioError, match="UTF-8"):
        load_scenario(binary)


# -- arbitrary input never raises anything but ScenarioError --------------------------------------

KEYS = ["name", "crs", "origin", "infrastructure", "mission", "aircraft", "no_fly",
        "base_station", "radio", "storage", "planner", "sim", "line", "file", "row_m", "dof_m",
        "start", "goal", "altitude_m", "airspeed_mps", "model", "polygon", "position",
        "azimuth_deg", "beamwidth_deg", "max_range_m", "turbulence", "seed", "cell_m",
        "x"]  # fmt: skip
scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
    st.sampled_from(["EPSG:4326", "local", "c172x", "3gpp-rma-av", "severe", "line.geojson"]),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=5),
        st.dictionaries(st.sampled_from(KEYS), inner, max_size=5),
    ),
    max_leaves=25,
)
BASE = tomllib.loads(BASE_TOML)


def _leaves(data, path=()):
    if isinstance(data, dict):
        for k, v in data.items():
            yield from _leaves(v, (*path, k))
    elif isinstance(data, list):
        for i, v in enumerate(data):
            yield from _leaves(v, (*path, i))
    yield path


def _replace(data, path, value):
    if not path:
        return value
    head, rest = path[0], path[1:]
    if isinstance(data, dict):
        return {**data, head: _replace(data[head], rest, value)}
    out = list(data)
    out[head] = _replace(out[head], rest, value)
    return out


@pytest.mark.slow  # a fuzz run of 300 documents
@settings(deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.dictionaries(st.sampled_from(KEYS), values, max_size=8))
def test_arbitrary_documents_only_raise_scenario_error(data) -> None:
    with contextlib.suppress(ScenarioError):
        parse_scenario(data, "fuzz.toml")


@settings(deadline=None)
@given(st.data())
def test_mutated_valid_documents_only_raise_scenario_error(data) -> None:
    paths = list(_leaves(BASE))
    path = data.draw(st.sampled_from(paths))
    mutated = _replace(BASE, path, data.draw(values))
    try:
        parse_scenario(mutated, "fuzz.toml")
    except ScenarioError as e:
        assert str(e).startswith("fuzz.toml")


@settings(deadline=None)
@given(st.text(max_size=300))
def test_arbitrary_text_files_only_raise_scenario_error(tmp_path_factory, text: str) -> None:
    path = tmp_path_factory.mktemp("fuzz") / "s.toml"
    path.write_text(text, encoding="utf-8")
    with contextlib.suppress(ScenarioError):
        load_scenario(path)


def test_an_unknown_validation_aircraft_is_refused_naming_its_field(write_scenario) -> None:
    path = write_scenario(BASE_TOML + '\n[validation]\naircraft = ["J3Cub", "nosuch"]\n')
    message = r"s\.toml: validation\.aircraft: unknown JSBSim aircraft 'nosuch'"
    with pytest.raises(ScenarioError, match=message):
        load_scenario(path)
