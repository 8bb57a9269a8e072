"""What a scenario's own JSBSim aircraft makes JSBSim read, confined and bounded before it loads.

A scenario is untrusted input, and so is the aircraft in its ``aircraft_dir``: its XML names
further files (``<engine file="...">``, ``<system file="...">``, any model section's ``file``
attribute) that JSBSim opens with no limit of place or size. An absolute path or a ``..`` out
of the folder could make JSBSim read ``/dev/zero`` (and never return) or any file of the
machine. Here every file the aircraft names is found the way JSBSim finds it and must lie
inside the aircraft folder or the jsbsim package's own data (its shipped engines and systems),
be a regular file and be bounded in size; the files inside the folder are read in turn.

JSBSim's lookup (FGModelLoader::Open, FGModel/FGPropulsion/FGFCS::FindFullPathName in
JSBSim 1.2): an absolute name is opened as is; a relative one is tried in the model's folder,
its ``Engines`` and ``Systems`` subfolders, then the engine and systems paths, with ``.xml``
appended unless the name already ends in it; the first that exists is opened.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from collections import deque
from pathlib import Path, PurePath

from .limits import MAX_AIRCRAFT_XML_BYTES, InputFileError, read_bounded

MAX_AIRCRAFT_FILES = 256  # files one aircraft may pull in (the shipped ones use at most ~20)
OUTSIDE_HINT = "a scenario's aircraft may use only files in its folder and jsbsim's own"


class AircraftFileError(ValueError):
    """A file a scenario's aircraft names is outside its folder, unreadable or too large;
    the message names the file that names it and the attribute, never the content."""


def _candidates(name: str, model_dir: Path, engine_dir: Path, systems_dir: Path) -> list[Path]:
    """Where JSBSim looks for a relative ``file`` attribute ``name``, in its order."""
    rel = name if PurePath(name).suffix == ".xml" else f"{name}.xml"
    bases = (model_dir, model_dir / "Engines", model_dir / "Systems", engine_dir, systems_dir)
    return [base / rel for base in bases]


def aircraft_files(
    model_xml: Path, folder: Path, jsbsim_root: Path | None, shown_folder: str
) -> list[Path]:
    """Every file a user's aircraft ``model_xml`` (``folder/MODEL/MODEL.xml``) makes JSBSim
    open, found as JSBSim finds it (module docstring), the model's own XML first.

    ``jsbsim_root``: the jsbsim package's data folder (its ``engine`` and ``systems`` paths,
    which fitl passes to JSBSim), trusted. ``shown_folder``: ``folder`` as the user wrote it
    (messages name files from there).
    Raises :class:`AircraftFileError` for a file outside ``folder`` and ``jsbsim_root``, not a
    regular file, larger than MAX_AIRCRAFT_XML_BYTES, not XML, or one too many.
    """
    inside = [folder.resolve()]
    if jsbsim_root is not None:
        inside.append(jsbsim_root.resolve())
    engine_dir = (jsbsim_root or folder) / "engine"
    systems_dir = (jsbsim_root or folder) / "systems"
    model_dir = model_xml.parent
    found: list[Path] = []
    seen: set[Path] = set()

    def shown(path: Path) -> str:
        return f"{shown_folder}/{os.path.relpath(os.path.normpath(path), folder)}"

    todo: deque[tuple[Path, str]] = deque([(model_xml, shown(model_xml))])
    while todo:
        path, label = todo.popleft()
        real = path.resolve()
        if real in seen:
            continue
        seen.add(real)
        if len(seen) > MAX_AIRCRAFT_FILES:
            raise AircraftFileError(
                f"{label}: more than {MAX_AIRCRAFT_FILES} files in one aircraft"
            )
        found.append(path)
        if jsbsim_root is not None and real.is_relative_to(inside[-1]):
            continue  # jsbsim's own data: trusted, and not ours to read
        try:
            root = ET.fromstring(read_bounded(path, label, MAX_AIRCRAFT_XML_BYTES))
        except InputFileError as e:
            raise AircraftFileError(str(e)) from None
        except ET.ParseError as e:
            raise AircraftFileError(f"{label}: not valid XML ({e})") from None
        for el in root.iter():
            name = el.get("file")
            if not name:
                continue
            where = f'{label}: <{el.tag} file="{name}">'
            if PurePath(name).is_absolute():
                raise AircraftFileError(f"{where}: an absolute path ({OUTSIDE_HINT})")
            for candidate in _candidates(name, model_dir, engine_dir, systems_dir):
                if not candidate.exists():
                    continue
                target = candidate.resolve()
                if not any(target.is_relative_to(d) for d in inside):
                    raise AircraftFileError(
                        f"{where}: outside the aircraft's folder ({OUTSIDE_HINT})"
                    )
                todo.append((candidate, shown(candidate)))
                break  # JSBSim opens the first that exists
    return found
