"""A flight log from another tool: positions as ``foxglove.LocationFix`` on some topic.

A real flight converted to MCAP, a ROS 2 bag, another simulator: what they share is a stream of
positions, ``foxglove.LocationFix`` (or ROS 2's ``sensor_msgs/msg/NavSatFix``, the same three
fields) in JSON, protobuf or ROS 2 (CDR) encoding. :func:`read_foreign_log` turns one into the
:class:`~logs.reader.FlightLog` the checker takes, checked against a scenario given by the user
(or the log's own ``/scenario``):

- time: each message's MCAP log time, from the first position's (seconds);
- ``/aircraft/state``: ``x_m, y_m`` from latitude/longitude in the scenario's local frame
  (``scenarios.frame``), ``alt_m`` the fix's altitude as logged (LocationFix says above the
  WGS84 ellipsoid; fitl has no geoid, so it is taken as the mission's MSL: a few tens of metres
  apart in places), ground speed and heading from successive positions; airspeed, attitude and
  throttle are not known (NaN: no check fires on a value that was never logged);
- ``/link``: the scenario's link budget and buffer along the track (``scenarios.link``,
  ``scenarios.buffer``): the log has no link of its own, so storage is judged from the
  physics, as SPEC.md asks of every log;
- ``sim.log_rate_hz`` of the scenario becomes the positions' median rate, since that is the
  rate the log was written at and a gap is judged against it (SPEC.md ``evidence``);
- ``/route``: the log's own, if it has a fitl ``/route``.

The file is read by the same pass over its records as fitl's own logs (:mod:`logs.mcapscan`:
every CRC checked, a damaged part listed as damage, what could be read kept). JSON messages
are decoded by :mod:`logs.fastdecode` where they fit (a converted real flight's are), else one
by one with ``json``, which says which message is wrong; protobuf and ROS 2 by the ``mcap``
package's decoder factories (``mcap-protobuf-support``, ``mcap-ros2-support``) from the
schemas the file carries.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from mcap.decoder import DecoderFactory
from mcap.records import Schema
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory

from scenarios import Scenario, ScenarioError, parse_scenario
from scenarios.buffer import integrate
from scenarios.frame import lonlat_to_local
from scenarios.link import link_at, station_name

from . import fastdecode, schemas
from .autopilot import SERIES_FIELDS, SOURCE_TOPIC, source_record
from .columns import Columns
from .errors import LogError
from .glitches import find_jumps, jump_text, max_ground_speed_mps
from .mcapscan import Damage, Scan, TopicMessages
from .reader import FlightLog, log_of_scan, scan_mcap, time_sorted

# schema names that carry latitude/longitude/altitude, as the encodings spell them
POSITION_SCHEMAS = frozenset(
    {
        "foxglove.LocationFix",  # protobuf, jsonschema, flatbuffer
        "foxglove_msgs/msg/LocationFix",  # ROS 2
        "foxglove_msgs/LocationFix",
        "sensor_msgs/msg/NavSatFix",
        "sensor_msgs/NavSatFix",
    }
)
POSITION_FIELDS = ("latitude", "longitude", "altitude")


@dataclass(frozen=True)
class ForeignLog:
    """A foreign log, read: the :class:`FlightLog` to check, the topic its positions came from,
    and whether the file carried a ``/scenario`` of its own (the command says which it used)."""

    log: FlightLog
    fix_topic: str
    logged_scenario: bool


class _JsonDecoderFactory(DecoderFactory):
    """JSON messages (any schema, or none): one ``json.loads``."""

    def decoder_for(
        self, message_encoding: str, schema: Schema | None
    ) -> Callable[[bytes], Any] | None:
        return json.loads if message_encoding.lower() == "json" else None


_FACTORIES: tuple[DecoderFactory, ...] = (
    _JsonDecoderFactory(),
    ProtobufDecoderFactory(),
    Ros2DecoderFactory(),
)


def foreign_hint(path: str | Path) -> str:
    """For the error on a log that is not fitl's: how to check its positions, or ""."""
    try:
        topics = _with_messages(scan_mcap(Path(path), lambda _: False))
    except LogError:
        return ""
    found = sorted(n for n, t in topics.items() if _is_position(t.schema))
    if not found or schemas.STATE.name in topics:
        return ""
    return f" (its positions on {', '.join(found)} can be checked with --scenario SCENARIO)"


def _is_position(schema: Schema | None) -> bool:
    return schema is not None and schema.name in POSITION_SCHEMAS


def _scan(path: Path, display: bool = True, fix_topic: str | None = None) -> Scan:
    """One pass over the file, every topic's payloads kept but the attitude and airspeed
    when they are not to be ``display``-ed (no check reads them) nor the ``fix_topic``."""
    return scan_mcap(
        path, lambda topic: display or topic not in SERIES_FIELDS or topic == fix_topic
    )


def _with_messages(scanned: Scan) -> dict[str, TopicMessages]:
    """The topics that have messages (a channel declared and never written is no topic)."""
    return {name: topic for name, topic in scanned.topics.items() if topic.times_ns}


def _is_json(topic: TopicMessages) -> bool:
    return topic.encoding.lower() == "json"


def _decoder(topic: TopicMessages, label: str) -> Callable[[bytes], Any]:
    encoding = topic.encoding
    for factory in _FACTORIES:
        try:
            decode = factory.decoder_for(encoding, topic.schema)
        except Exception as e:  # a schema the decoder cannot parse
            raise LogError(
                f"{label}: {topic.topic}: cannot read its {encoding} schema: {e}"
            ) from None
        if decode is not None:
            return decode
    raise LogError(
        f"{label}: {topic.topic}: message encoding {encoding!r} is not one fitl reads"
        " (json, protobuf, cdr)"
    )


def _field(message: Any, name: str) -> Any:
    return message.get(name) if isinstance(message, dict) else getattr(message, name, None)


def _positions(topic: TopicMessages, label: str) -> tuple[np.ndarray, np.ndarray]:
    """(log times ns, n x 3 lat/lon/alt) of ``topic``, time-sorted; non-finite fixes dropped
    (a receiver without a fix writes NaN: a gap in the evidence, not a position)."""
    decode = _decoder(topic, label)
    sorted_times, payloads = time_sorted(topic.times_ns, topic.payloads or [])
    fast = fastdecode.positions(payloads) if _is_json(topic) else None
    if fast is not None:
        finite = np.isfinite(fast).all(axis=1)
        lat, lon = fast[finite, 0], fast[finite, 1]
        if ((np.abs(lat) <= 90.0) & (np.abs(lon) <= 180.0)).all():
            times_ns = np.asarray(sorted_times, dtype=np.int64)[finite]
            return times_ns, fast[finite]
        # else one is out of range: the loop below names the first
    name = topic.topic
    times, values = [], []
    for t_ns, data in zip(sorted_times, payloads, strict=True):
        at = f"(message at log time {t_ns / 1e9:.3f} s)"
        try:
            message = decode(data)
        except Exception:
            raise LogError(f"{label}: {name}: cannot decode the message {at}") from None
        row = []
        for field in POSITION_FIELDS:
            v = _field(message, field)
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise LogError(f"{label}: {name}: {field} must be a number {at}")
            row.append(float(v))
        lat, lon, _ = row
        if not all(math.isfinite(v) for v in row):
            continue
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            raise LogError(f"{label}: {name}: latitude/longitude out of range {at}")
        times.append(t_ns)
        values.append(row)
    return np.asarray(times, dtype=np.int64), np.asarray(values, dtype=float).reshape(-1, 3)


def _choose_topic(
    topics: dict[str, TopicMessages], fix_topic: str | None, label: str
) -> TopicMessages:
    found = {n: t for n, t in topics.items() if _is_position(t.schema)}
    listing = ", ".join(sorted(found)) or "none"
    if fix_topic is not None:
        if fix_topic not in topics:
            raise LogError(
                f"{label}: --fix-topic {fix_topic}: no such topic (position topics: {listing})"
            )
        return topics[fix_topic]
    if not found:
        raise LogError(f"{label}: no foxglove.LocationFix (or NavSatFix) topic: nothing to check")
    if len(found) == 1:
        return next(iter(found.values()))
    if schemas.FIX.name in found:
        return found[schemas.FIX.name]
    raise LogError(f"{label}: several position topics ({listing}): choose one with --fix-topic")


def _logged_json(topics: dict[str, TopicMessages], name: str, label: str) -> Any:
    topic = topics.get(name)
    if topic is None or not topic.payloads:
        return None
    try:
        return _decoder(topic, label)(topic.payloads[-1])
    except LogError:
        raise
    except Exception:
        raise LogError(f"{label}: {name}: cannot decode the message") from None


def _series_tables(topics: dict[str, TopicMessages], label: str) -> dict[str, Columns]:
    """The attitude and airspeed topics ``fitl convert`` writes, as columns (for the report);
    a field that is not a number is NaN (they are shown, never judged)."""
    out = {}
    for name, fields in SERIES_FIELDS.items():
        topic = topics.get(name)
        if topic is None or not topic.payloads:
            continue
        decode = _decoder(topic, label)
        times, payloads = time_sorted(topic.times_ns, topic.payloads or [])
        values = fastdecode.numbers(payloads, fields) if _is_json(topic) else None
        if values is None:
            values = _numbers_one_by_one(decode, payloads, fields)
        out[name] = Columns(np.array(times, dtype=np.int64) / 1e9, values)
    return out


def _numbers_one_by_one(
    decode: Callable[[bytes], Any], payloads: list[bytes], fields: tuple[str, ...]
) -> dict[str, np.ndarray]:
    values = {f: np.full(len(payloads), np.nan) for f in fields}
    for i, data in enumerate(payloads):
        try:
            message = decode(data)
        except Exception:
            continue  # an undecodable display value is not shown
        for f in fields:
            v = _field(message, f)
            if isinstance(v, int | float) and not isinstance(v, bool):
                values[f][i] = v
    return values


def _with_log_rate(scenario: Scenario, t_s: np.ndarray, label: str) -> tuple[dict, Scenario]:
    """The scenario as a dict and model, with ``sim.log_rate_hz`` the positions' median rate."""
    data = scenario.to_dict()
    dt = np.diff(t_s)
    dt = dt[dt > 0]
    if len(dt):
        rate_hz = float(1.0 / np.median(dt))
        sim = data.setdefault("sim", {})
        sim["log_rate_hz"] = rate_hz
        sim["rate_hz"] = max(float(sim.get("rate_hz") or 0.0), rate_hz)
    try:
        return data, parse_scenario(data, f"{label}: scenario")
    except ScenarioError as e:
        raise LogError(str(e)) from None


def _motion(t_s: np.ndarray, x_m: np.ndarray, y_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ground speed (m/s) and compass heading (deg: 0 north, clockwise) from the positions,
    by central differences (one-sided at the ends); NaN with fewer than two samples."""
    if len(t_s) < 2:
        return np.full(len(t_s), np.nan), np.full(len(t_s), np.nan)
    with np.errstate(invalid="ignore", divide="ignore"):
        vx, vy = np.gradient(x_m, t_s), np.gradient(y_m, t_s)
    return np.hypot(vx, vy), np.degrees(np.arctan2(vx, vy)) % 360.0


def _tables(
    scenario: Scenario, t_s: np.ndarray, fix: np.ndarray, xy_m: tuple[np.ndarray, np.ndarray]
) -> dict[str, Columns]:
    """``/aircraft/state``, ``/link`` and ``/aircraft/fix`` of the positions ``fix`` (lat,
    lon, alt), at ``xy_m`` in the scenario's local frame."""
    lat, lon, alt = fix[:, 0], fix[:, 1], fix[:, 2]
    x, y = xy_m
    speed, heading = _motion(t_s, x, y)
    unknown = np.full(len(t_s), np.nan)
    state = {
        "t_s": t_s,
        "x_m": x,
        "y_m": y,
        "alt_m": alt,
        "airspeed_mps": unknown,
        "groundspeed_mps": speed,
        "roll_deg": unknown,
        "pitch_deg": unknown,
        "heading_deg": heading,
        "throttle": unknown,
        "waypoint": unknown,
        "crosstrack_m": unknown,
    }
    budget = link_at(scenario, x, y, alt)
    storage = scenario.storage
    buffer = integrate(t_s, budget.rate_mbps, storage.capacity_mb, storage.video_mbps)
    names = [station_name(scenario, i) for i in range(len(scenario.base_stations))]
    stations = [names[i] if i >= 0 else None for i in budget.station_index.tolist()]
    link = {
        "t_s": t_s,
        "station": np.array(stations, dtype=object),
        "distance_m": budget.distance_m,
        "pathloss_db": budget.pathloss_db,
        "snr_db": budget.snr_db,
        "rate_mbps": budget.rate_mbps,
        "buffer_mb": buffer.buffer_mb,
        "dropped_mb": buffer.dropped_mb,
    }
    fix_columns = {"latitude": lat, "longitude": lon, "altitude": alt}
    return {
        schemas.STATE.name: Columns(t_s, state),
        schemas.LINK.name: Columns(t_s, link),
        schemas.FIX.name: Columns(t_s, fix_columns),
    }


def read_foreign_log(
    path: str | Path, scenario: Scenario | None = None, fix_topic: str | None = None
) -> ForeignLog:
    """The positions of ``fix_topic`` (default: the log's only position topic, or
    ``/aircraft/fix``) as a :class:`FlightLog` for ``scenario`` (default: the log's
    ``/scenario``). Raises :class:`LogError` for what cannot be checked."""
    path = Path(path)
    return _foreign(path, _scan(path), scenario, fix_topic)


def _foreign(
    path: Path,
    scanned: Scan,
    scenario: Scenario | None,
    fix_topic: str | None,
    display: bool = True,
) -> ForeignLog:
    label = str(path)
    topics = _with_messages(scanned)
    logged = _logged_json(topics, schemas.SCENARIO.name, label)
    if scenario is None:
        if not isinstance(logged, dict):
            raise LogError(
                f"{label}: no /scenario in the log: give the scenario to check it against"
                " with --scenario"
            )
        try:
            scenario = parse_scenario(logged, f"{label}: /scenario")
        except ScenarioError as e:
            raise LogError(str(e)) from None
    topic = _choose_topic(topics, fix_topic, label)
    times_ns, fix = _positions(topic, label)
    if not len(times_ns):
        raise LogError(f"{label}: {topic.topic}: no position with a fix: nothing to check")
    route = _logged_json(topics, schemas.ROUTE.name, label)
    geojson = route.get("geojson") if isinstance(route, dict) else None
    try:
        route_fc = json.loads(geojson) if isinstance(geojson, str) else None
    except ValueError:
        route_fc = None  # a foreign /route is for display only: a bad one is not drawn
    source = source_record(_logged_json(topics, SOURCE_TOPIC, label))
    log = positions_log(
        path,
        scenario,
        topic.topic,
        times_ns,
        fix,
        complete=scanned.complete and source.complete,
        # the file's own damage (a chunk that fails its CRC, a cut), then the original's
        damage=scanned.damage + source.damage,
        route=route_fc if isinstance(route_fc, dict) else None,
        series=_series_tables(topics, label) if display else None,
    )
    return ForeignLog(log, topic.topic, isinstance(logged, dict))


def positions_log(
    path: Path,
    scenario: Scenario,
    source: str,
    times_ns: np.ndarray,
    fix: np.ndarray,
    *,
    complete: bool = True,
    damage: tuple[Damage, ...] = (),
    route: dict[str, Any] | None = None,
    series: dict[str, Columns] | None = None,
) -> FlightLog:
    """The :class:`FlightLog` of positions only: ``times_ns`` (the log's clock, increasing) and
    ``fix`` (n x 3: latitude, longitude, altitude above MSL), named ``source`` as the log names
    them, checked against ``scenario``. Times become seconds from the first position;
    ``damage`` (times in seconds of the log's clock) moves with them. A jump faster than the
    aircraft can fly (:mod:`logs.glitches`) is damage too, and the samples after it that it
    could not have reached are left out of the track (the positions' own table, the evidence,
    keeps them: a glitch is not also a gap). ``series``: more topics for the report."""
    label = str(path)
    t_s = (times_ns - times_ns[0]) / 1e9
    data, model = _with_log_rate(scenario, t_s, label)
    x, y = lonlat_to_local(fix[:, 1], fix[:, 0], model.origin)
    max_speed = max_ground_speed_mps(model)
    trusted, jumps = find_jumps(t_s, x, y, max_speed)
    t0_s = times_ns[0] / 1e9
    moved = [_shifted(d, t0_s) for d in damage]
    moved += [
        Damage(
            jump_text(j, t_s, max_speed),
            float(t_s[j.index - 1]),
            float(t_s[max(j.untrusted[1] - 1, j.index)]),
        )
        for j in jumps
    ]
    tables = _tables(model, t_s[trusted], fix[trusted], (x[trusted], y[trusted]))
    evidence = Columns(t_s, {name: fix[:, i] for i, name in enumerate(POSITION_FIELDS)})
    more = {k: _shifted_columns(v, t0_s) for k, v in (series or {}).items()}
    return FlightLog(
        path=path,
        scenario=data,
        scenario_model=model,
        # the positions also under their own topic, the only evidence: state and link are
        # made from them, so a gap is one finding, named as the user's log names it
        tables={**more, **tables, source: evidence},
        route=route,
        truncated=not complete,
        damage=tuple(d for d in moved if d is not None),
        evidence_topics=(source,),
    )


def _shifted(d: Damage, t0_s: float) -> Damage | None:
    """``d`` in seconds from the first position (``t0_s`` on the log's clock); None when it
    all lies before it (it cost no position)."""
    if d.t_end_s is not None and d.t_end_s < t0_s:
        return None
    t0 = None if d.t_start_s is None else max(d.t_start_s - t0_s, 0.0)
    t1 = None if d.t_end_s is None else d.t_end_s - t0_s
    return dataclasses.replace(d, t_start_s=t0, t_end_s=t1)


def _shifted_columns(c: Columns, t0_s: float) -> Columns:
    return Columns(c.log_time_s - t0_s, c.fields)


@dataclass(frozen=True)
class LoadedFlight:
    """What ``fitl check``/``report`` check: the log, and notes for the user's terminal."""

    log: FlightLog
    notes: tuple[str, ...]


def load_flight(
    path: str | Path,
    scenario: Scenario | None = None,
    scenario_label: str = "",
    fix_topic: str | None = None,
    display: bool = True,
) -> LoadedFlight:
    """What ``fitl check FLIGHT [--scenario S] [--fix-topic T]`` checks. A fitl log (one with
    ``/aircraft/state``) is read by :func:`read_log`; given ``fix_topic``, or when the log has
    no ``/aircraft/state``, its positions are read by :func:`read_foreign_log`. ``scenario``,
    when given, replaces the log's ``/scenario`` (``scenario_label`` names it in the notes,
    which say so for the user's terminal). ``display``: also the attitude and airspeed that
    ``fitl convert`` writes (for the report; no check reads them). The file is read once,
    whichever of the two takes it."""
    path = Path(path)
    instead = f"checking against {scenario_label or (scenario.name if scenario else '')},"
    instead += " not the log's /scenario"
    scanned = _scan(path, display, fix_topic)  # one pass, whichever reader takes the log
    if fix_topic is None:
        try:
            log = log_of_scan(path, scanned)
        except LogError:
            if schemas.STATE.name in _with_messages(scanned):  # a fitl log, damaged: its error
                raise
        else:
            if scenario is None:
                return LoadedFlight(log, ())
            # everything else stays, the damage the reader found first of all
            replaced = dataclasses.replace(
                log,
                scenario=scenario.to_dict(),
                scenario_model=scenario,
                own_scenario=log.scenario_model,
            )
            return LoadedFlight(replaced, (instead,))
    foreign = _foreign(path, scanned, scenario, fix_topic, display)
    notes = [f"positions from {foreign.fix_topic}"]
    if scenario is not None and foreign.logged_scenario:
        notes.append(instead)
    return LoadedFlight(foreign.log, tuple(notes))
