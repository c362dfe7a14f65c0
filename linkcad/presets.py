"""Hardware and printer presets (TOML files under ``templates/``)."""

import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from .errors import LinkcadError


def templates_dir():
    """Path of the ``templates`` folder (installed copy, else the source tree)."""
    installed = resources.files("linkcad") / "templates"
    if installed.is_dir():
        return Path(str(installed))
    return Path(__file__).resolve().parent.parent / "templates"


@dataclass(frozen=True)
class Hardware:
    """Joint hardware and bar stock, all in mm.

    Attributes
    ----------
    bolt_diameter, clearance_hole, head_diameter, washer_od : float, mm
    bar_width : float, mm
        Bar size in the scissor unit's plane.
    bar_thickness : float, mm
        Bar size along the joint axis (one layer).
    axial_gap, clearance : float, mm
        Gap between stacked layers; free clearance between non-mating parts.
    """

    name: str
    bolt_diameter: float
    clearance_hole: float
    head_diameter: float
    washer_od: float
    bar_width: float
    bar_thickness: float
    axial_gap: float
    clearance: float

    @property
    def joint_radius(self):
        """Radius of the cylinder a joint occupies in its unit's plane, mm."""
        return 0.5 * max(self.washer_od, self.bar_width, self.head_diameter)


_KEYS = {
    "bolt_diameter": ("bolt", "diameter"),
    "clearance_hole": ("bolt", "clearance_hole"),
    "head_diameter": ("bolt", "head_diameter"),
    "washer_od": ("bolt", "washer_od"),
    "bar_width": ("bar", "width"),
    "bar_thickness": ("bar", "thickness"),
    "axial_gap": ("gaps", "axial"),
    "clearance": ("gaps", "clearance"),
}


def load_hardware(name_or_path="m3"):
    """Load a hardware preset by name (``templates/hardware/NAME.toml``) or path.

    Raises
    ------
    LinkcadError
        Unknown preset, unreadable TOML, a missing key or a non-positive size.
    """
    path = Path(name_or_path)
    if not path.suffix:
        path = templates_dir() / "hardware" / f"{name_or_path}.toml"
    if not path.is_file():
        known = sorted(p.stem for p in (templates_dir() / "hardware").glob("*.toml"))
        raise LinkcadError("no such hardware preset", source=str(path),
                           fix=f"use one of {known} or a path to a .toml file")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise LinkcadError(f"not valid TOML ({exc})", source=str(path)) from None
    values = {}
    for key, (section, field) in _KEYS.items():
        try:
            value = float(data[section][field])
        except (KeyError, TypeError, ValueError):
            raise LinkcadError("missing or non-numeric key", source=str(path),
                               item=f"[{section}] {field}",
                               fix="copy templates/hardware/m3.toml and edit it") from None
        if value < 0 or (section != "gaps" and value == 0):
            raise LinkcadError(f"must be {'>= 0' if section == 'gaps' else '> 0'}, got {value}",
                               source=str(path), item=f"[{section}] {field}")
        values[key] = value
    return Hardware(name=str(data.get("name", path.stem)), **values)
