"""Flyability checks written in Python, beside the scenario items the plugin makes."""


def test_holds_the_line_in_a_strong_crosswind(fitl_flight):
    flight = fitl_flight("corridor.toml", "corridor.route.geojson", wind="12@135")
    assert flight.ok, flight
    assert flight.metrics.max_crosstrack_m < 25
