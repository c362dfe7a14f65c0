"""Hardware and printer presets (TOML files under ``templates/``)."""

import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from linkcad.errors import LinkcadError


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
    head_height, washer_thickness, nut_height, nut_width : float, mm
    bolt_lengths : tuple of float, mm
        Stock bolt lengths, ascending.
    pilot_hole, pin_engagement : float, mm
        Hub bosses: pilot hole for a thread-forming screw and its depth in use.
    thread : str
        bd_warehouse size name, e.g. ``"M3-0.5"``.
    material : str
    density : float, g/cm^3
    plate : (2,) float, mm
        Build plate size.
    label_size, label_depth : float, mm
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
    head_height: float = 3.0
    washer_thickness: float = 0.5
    nut_height: float = 4.0
    nut_width: float = 5.5
    pilot_hole: float = 2.5
    pin_engagement: float = 6.0
    label_size: float = 3.0
    label_depth: float = 0.4
    density: float = 1.24
    bolt_lengths: tuple = (6, 8, 10, 12, 16, 20, 25, 30, 35, 40, 45, 50)
    thread: str = "M3-0.5"
    material: str = "PLA"
    plate: tuple = (220.0, 220.0)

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
    "head_height": ("bolt", "head_height"),
    "washer_thickness": ("bolt", "washer_thickness"),
    "nut_height": ("bolt", "nut_height"),
    "nut_width": ("bolt", "nut_width"),
    "pilot_hole": ("hub", "pilot_hole"),
    "pin_engagement": ("hub", "engagement"),
    "label_size": ("print", "label_size"),
    "label_depth": ("print", "label_depth"),
    "density": ("print", "density"),
}


#: Smallest wall a printed bar keeps round its clearance hole, mm.
MIN_WALL = 0.8


def known_presets():
    """Names of the presets under ``templates/hardware``."""
    return sorted(p.stem for p in (templates_dir() / "hardware").glob("*.toml"))


def load_hardware(name_or_path="m3"):
    """Load a hardware preset by name (``templates/hardware/NAME.toml``) or path.

    Raises
    ------
    LinkcadError
        Unknown preset, unreadable or non-UTF-8 TOML, a missing key, a size
        that is not a finite positive number, or sizes that contradict each
        other (a hole smaller than its bolt, a bar narrower than its hole...).
    """
    path = Path(name_or_path)
    named = not path.suffix and len(path.parts) == 1
    if named:
        path = templates_dir() / "hardware" / f"{name_or_path}.toml"
    if not path.is_file():
        raise LinkcadError("no such hardware preset",
                           source=str(name_or_path) if named else str(path), item="--hardware",
                           fix=f"use one of {known_presets()}, 'none', or a path to a .toml file")
    src = str(name_or_path) if named else str(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise LinkcadError("not a UTF-8 text file", source=src,
                           fix="save the preset as UTF-8 TOML") from None
    except tomllib.TOMLDecodeError as exc:
        raise LinkcadError(f"not valid TOML ({exc})", source=src,
                           fix="correct that line, or start again from "
                               "templates/hardware/m3.toml") from None
    return from_data(data, src, path.stem)


def from_data(data, src, default_name):
    """A :class:`Hardware` from a preset's TOML tables (``data``: section -> key -> value,
    as :func:`to_data` writes them), validated as :func:`load_hardware` does; ``src``
    names it in errors."""
    values = {}
    for key, (section, field) in _KEYS.items():
        try:
            value = float(data[section][field])
        except (KeyError, TypeError, ValueError):
            raise LinkcadError("missing or non-numeric key", source=src,
                               item=f"[{section}] {field}",
                               fix="copy templates/hardware/m3.toml and edit it") from None
        if not math.isfinite(value) or value < 0 or (section != "gaps" and value == 0):
            raise LinkcadError(f"must be a finite number {'>= 0' if section == 'gaps' else '> 0'}"
                               f", got {value}", source=src, item=f"[{section}] {field}",
                               fix="set it to the part's size in mm, as in "
                                   "templates/hardware/m3.toml")
        values[key] = value
    try:
        lengths = tuple(sorted(float(x) for x in data["bolt"]["lengths"]))
        plate = tuple(float(x) for x in data["print"]["plate"])
        thread, material = data["bolt"]["thread"], data["print"]["material"]
        if not isinstance(thread, str) or not isinstance(material, str) or not lengths or \
                len(plate) != 2 or not all(math.isfinite(x) and x > 0 for x in lengths + plate):
            raise ValueError
    except (KeyError, TypeError, ValueError):
        raise LinkcadError("missing or malformed list or name", source=src,
                           item="[bolt] lengths, thread / [print] plate, material",
                           fix="copy templates/hardware/m3.toml and edit it") from None
    consistent(values, lengths, plate, src)
    name = data.get("name", default_name)
    return Hardware(name=str(name), bolt_lengths=lengths, plate=plate, thread=thread,
                    material=material, **values)


def to_data(hw):
    """A :class:`Hardware` as its preset's TOML tables (what :func:`from_data` reads):
    the record a run keeps of the hardware it was designed with
    (``hardware_spec`` in linkage.json), so that its later stages use that hardware
    even when it came from a file that has since moved or changed."""
    data = {"name": hw.name}
    for key, (section, field) in _KEYS.items():
        data.setdefault(section, {})[field] = float(getattr(hw, key))
    data["bolt"].update(lengths=list(hw.bolt_lengths), thread=hw.thread)
    data["print"].update(plate=list(hw.plate), material=hw.material)
    return data


def to_toml(hw):
    """A :class:`Hardware` as preset TOML text (:func:`to_data`; :func:`load_hardware`
    reads it back equal), for a stage run in another process."""
    import json

    data = to_data(hw)
    out = [f"name = {json.dumps(data.pop('name'))}"]
    for section, table in data.items():
        out.append(f"\n[{section}]")
        out += [f"{k} = {json.dumps(v)}" for k, v in table.items()]
    return "\n".join(out) + "\n"


def recorded_hardware(record, source="linkage.json"):
    """The hardware a linkage.json ``record`` names (None: ideal joints): its
    ``hardware_spec`` (:func:`to_data`) when it has one, else the preset its
    ``hardware`` names (runs designed before the spec was recorded)."""
    name, spec = record.get("hardware"), record.get("hardware_spec")
    if name is None:
        return None
    if spec is None:
        return load_hardware(name)
    if not isinstance(spec, dict):
        raise LinkcadError("'hardware_spec' must be a table of the preset's sections",
                           source=source, item="hardware_spec",
                           fix="delete it to use the preset named by 'hardware'")
    return from_data(spec, f"{source}: hardware_spec", str(name))


def consistent(v, lengths, plate, src):
    """Refuse sizes that contradict each other, naming the key and the fix."""
    rules = [
        (v["clearance_hole"] > v["bolt_diameter"], "[bolt] clearance_hole",
         f"must be larger than the bolt ({v['bolt_diameter']:g} mm)"),
        (v["head_diameter"] > v["clearance_hole"], "[bolt] head_diameter",
         f"must be larger than the clearance hole ({v['clearance_hole']:g} mm)"),
        (v["washer_od"] > v["clearance_hole"], "[bolt] washer_od",
         f"must be larger than the clearance hole ({v['clearance_hole']:g} mm)"),
        (v["nut_width"] > v["bolt_diameter"], "[bolt] nut_width",
         f"must be larger than the bolt ({v['bolt_diameter']:g} mm)"),
        (v["bar_width"] >= v["clearance_hole"] + 2 * MIN_WALL, "[bar] width",
         f"must leave {MIN_WALL:g} mm walls round the {v['clearance_hole']:g} mm hole "
         f"(>= {v['clearance_hole'] + 2 * MIN_WALL:g} mm)"),
        (v["pilot_hole"] < v["bolt_diameter"], "[hub] pilot_hole",
         "must be smaller than the bolt"),
        (v["label_depth"] < 0.5 * v["bar_thickness"], "[print] label_depth",
         f"must be under half the bar thickness ({0.5 * v['bar_thickness']:g} mm)"),
        (max(lengths) > v["nut_height"], "[bolt] lengths",
         f"need a bolt longer than the nut ({v['nut_height']:g} mm)"),
        (min(plate) > v["bar_width"], "[print] plate", "is smaller than one bar"),
    ]
    for ok, item, what in rules:
        if not ok:
            raise LinkcadError(what, source=src, item=item,
                               fix="copy templates/hardware/m3.toml and edit it")
