"""scenarios.aircraft_xml: the files a scenario's own aircraft makes JSBSim open, found as
JSBSim finds them."""

from __future__ import annotations

from pathlib import Path

import pytest

from scenarios.aircraft_dirs import jsbsim_root_dir
from scenarios.aircraft_xml import AircraftFileError, aircraft_files

ROOT = jsbsim_root_dir()
pytestmark = pytest.mark.skipif(ROOT is None, reason="jsbsim is not installed")


def _mine(tmp_path: Path, extra: str) -> Path:
    assert ROOT is not None
    text = (ROOT / "aircraft" / "c172x" / "c172x.xml").read_text(encoding="utf-8")
    folder = tmp_path / "planes" / "mine"
    folder.mkdir(parents=True)
    xml = folder / "mine.xml"
    xml.write_text(text.replace("</fdm_config>", f"{extra}\n</fdm_config>"), encoding="utf-8")
    return xml


def test_the_files_are_those_jsbsim_opens_in_its_order(tmp_path: Path) -> None:
    xml = _mine(tmp_path, '<system file="a"/><system file="Systems/b.xml"/>')
    systems = xml.parent / "Systems"
    systems.mkdir()
    (systems / "a.xml").write_text('<system><channel file="../Engines/e"/></system>')
    (systems / "b.xml").write_text("<system/>")
    (xml.parent / "Engines").mkdir()
    (xml.parent / "Engines" / "e.xml").write_text("<engine/>")
    # the model's folder is searched before its Systems subfolder: this a.xml is the one read
    (xml.parent / "a.xml").write_text("<system/>")
    found = aircraft_files(xml, tmp_path / "planes", ROOT, "planes")
    rel = [str(p.resolve().relative_to(tmp_path.resolve())) for p in found if tmp_path in p.parents]
    assert rel == ["planes/mine/mine.xml", "planes/mine/a.xml", "planes/mine/Systems/b.xml"]
    shipped = {p.name for p in found if tmp_path not in p.parents}
    assert {"eng_io320.xml", "prop_75in2f.xml"} <= shipped  # c172x's engine and propeller


def test_a_relative_path_out_of_the_folder_is_refused_and_named(tmp_path: Path) -> None:
    xml = _mine(tmp_path, '<system file="../../../secret"/>')
    (tmp_path.parent / "secret.xml").write_text("<system/>")
    with pytest.raises(AircraftFileError) as e:
        aircraft_files(xml, tmp_path / "planes", ROOT, "planes")
    assert str(e.value).startswith('planes/mine/mine.xml: <system file="../../../secret">: outside')


def test_a_name_no_folder_holds_is_left_to_jsbsim(tmp_path: Path) -> None:
    # JSBSim itself says "Could not open file" for it; nothing outside was found or read
    xml = _mine(tmp_path, '<system file="nowhere"/>')
    found = aircraft_files(xml, tmp_path / "planes", ROOT, "planes")
    assert all(p.stem != "nowhere" for p in found)
