"""The reference in docs/ is held to the code: every scenario key docs/scenario.md documents is
one the loader reads, and every key the loader reads is documented."""

from __future__ import annotations

import re
from pathlib import Path

from scenarios.loader import scenario_keys

DOCS = Path(__file__).resolve().parent.parent / "docs"
SECTION = re.compile(r"^#?\s*\[\[?([a-z_]+)\]\]?")  # [mission], [[no_fly]] (also commented)
KEY = re.compile(r"^#?\s*([a-z_][a-z0-9_]*)\s*=")  # key = ..., or # key = ... (an alternative)


def documented_keys(markdown: str) -> dict[str, set[str]]:
    """The keys of the TOML blocks of ``markdown``, per section ("" before the first)."""
    blocks = re.findall(r"```toml\n(.*?)```", markdown, flags=re.DOTALL)
    keys: dict[str, set[str]] = {"": set()}
    for block in blocks:
        section = ""
        for line in block.splitlines():
            if m := SECTION.match(line):
                section = m.group(1)
                keys.setdefault(section, set())
            elif m := KEY.match(line):
                keys[section].add(m.group(1))
    return keys


def test_every_documented_scenario_key_is_read_and_every_read_key_documented() -> None:
    documented = documented_keys((DOCS / "scenario.md").read_text(encoding="utf-8"))
    read = {section: set(keys) for section, keys in scenario_keys().items()}
    assert documented == read


def test_the_key_reader_sees_sections_alternatives_and_arrays_of_tables() -> None:
    text = '```toml\nname = "x"\n[[no_fly]]\nname = "a"\n# file = "z.geojson"\n[sim]\nseed = 0\n```'
    assert documented_keys(text) == {"": {"name"}, "no_fly": {"name", "file"}, "sim": {"seed"}}
