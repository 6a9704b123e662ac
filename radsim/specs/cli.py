"""``radsim spec``: print a preset as an editable spec file, or check spec files (every problem named).

::

    radsim spec show urban > drive.toml        # the preset's scenario and the sensor tables, commented
    radsim spec check drive.toml               # every problem, one line each with its key path (exit 2)
    radsim spec show drive.toml                # a file with every default filled in (what radsim.json records)
    radsim spec show urban --resolved

Then ``Simulator("drive.toml")``, ``radsim generate --spec drive.toml``, ``radsim score-ego --spec
drive.toml``, ``gymnasium.make("radsim/Urban-v0", spec="drive.toml")``. ``check`` also builds the
scene of seed 0 (a problem that depends on the draws names its key too) and notes actors the
clearance check left out. Every key: ``docs/specs.md``.
"""
from __future__ import annotations

from pathlib import Path

from ..cli import note
from ..errors import OptionError

SENSOR_HEADER = """\
# --- the sensors: View-of-Delft's by default ------------------------------------------------------
# Uncomment a key to change it (every key, its unit and range: docs/specs.md). A preset name may
# stand for a whole table (radar = "ideal", odometry = "none"); "none" stands for None."""


def sensor_template() -> str:
    """The sensor tables with every key commented out at its default (the unit and meaning beside it)."""
    from ..sensors.rig import SENSORS, SensorRig
    from .keys import sensor_rows
    from .toml import scalar
    from .spec import _defaults

    rig, radar, _, lidar, timing, odometry, labels, rays, _ = _defaults()
    values = {"radar": radar.to_dict(), "lidar": {"enabled": True, **lidar.to_dict()}, "timing": timing.to_dict(),
              "odometry": odometry.to_dict(), "labels": labels.to_dict(), "radar_rays": rays.to_dict()}
    rows = {r[0]: r for rs in sensor_rows().values() for r in rs}

    def line(path: str, value, active: bool = False) -> str:
        row = rows.get(path)
        what = ""
        if row:
            unit, text = row[2], row[4].replace("``", "")
            text = text.split(". ")[0].rstrip(".") if len(text) > 100 else text
            what = text if not unit or text.startswith(unit) else f"{unit}; {text}" if text else unit
        text = f"{path.split('.')[-1]} = {scalar(value)}"
        text = text if active else f"# {text}"
        return f"{text}  # {what}" if what else text

    out = [SENSOR_HEADER, "", "[rig]  # where the sensors sit in the ego frame (x forward, y left, z up; origin on "
                                  "the ground under the rear axle)"]
    for sensor in SENSORS:
        m = SensorRig().mounting(sensor).to_dict()
        inline = ", ".join(f"{k} = {round(v, 4)!r}" for k, v in m.items())
        out.append(f"# {sensor} = {{ {inline} }}  # VoD's; a table moves it (the keys not given keep these)")
    out += ["", "[radar]", 'preset = "vod"  # vod | ideal (no noise, no clutter, no limits)']
    big = {"materials", "default_material", "class_gain_db"}
    for k, v in values["radar"].items():
        if k not in big:
            out.append(line(f"radar.{k}", v))
    out.append("# [radar.materials.metal]  # a material's RCS density (replaced whole): diffuse_db, diffuse_exponent, "
               "specular_db, specular_width_deg")
    out += ["", "[lidar]", line("lidar.enabled", True, active=True)]
    out += [line(f"lidar.{k}", v) for k, v in values["lidar"].items() if k not in ("enabled", "elevations_deg")]
    for table in ("timing", "odometry", "labels", "radar_rays"):
        out += ["", f"[{table}]"]
        if table == "odometry":
            out.append('preset = "default"  # default | none (exact poses)')
        for k, v in values[table].items():
            if hasattr(v, "__len__") and not isinstance(v, str) and len(v) > 3:
                continue  # matrices: see docs/specs.md
            out.append(line(f"{table}.{k}", v))
    return "\n".join(out) + "\n"


def show_text(name: str, resolved: bool = False) -> str:
    """What ``radsim spec show NAME`` prints: a preset (editable, or resolved) or a file, resolved."""
    from ..scenario.builder import PRESET_NAMES, preset_text
    from .spec import Spec, is_spec_path
    from .toml import dumps

    if name in PRESET_NAMES and not resolved:
        top = '# raycaster = "embree"  # embree | pybullet (a top-level key: it stays above the tables)\n\n'
        return top + preset_text(name).rstrip() + "\n\n" + sensor_template()
    if name in PRESET_NAMES:
        spec, title = Spec.load({"scenario": {"preset": name}}), f"preset {name}"
    elif is_spec_path(name) or Path(name).is_file():
        spec, title = Spec.load(name), str(name)
    else:
        raise OptionError(f"spec show {name}: neither a preset ({', '.join(PRESET_NAMES)}) nor a spec file "
                          "(.toml, .json)")
    header = (f"radsim spec, resolved from {title}: every key at its value (the defaults filled in).\n"
              "Simulator.from_spec / radsim generate --spec read it as it is; docs/specs.md has every key.")
    return dumps(spec.to_dict(), header=header)


def add_arguments(parser) -> None:
    parser.add_argument("action", choices=("show", "check"), help="show: print a spec; check: list its problems")
    parser.add_argument("names", nargs="+", metavar="PRESET_OR_FILE",
                        help="show: a preset name or a spec file; check: spec files")
    parser.add_argument("--resolved", action="store_true", help="show: every default filled in (a file always is)")


def run(args) -> int:
    from ..cli import existing_file
    from .spec import Spec, problems

    if args.action == "show":
        if len(args.names) > 1:
            raise OptionError("spec show takes one preset or file")
        print(show_text(args.names[0], args.resolved), end="")
        return 0
    if args.resolved:
        raise OptionError("--resolved applies to spec show only")
    bad = 0
    for name in args.names:
        path = existing_file(name, "spec file")
        found = problems(path)
        for p in found:
            print(f"{path}: {p}")
        bad += len(found)
        if not found:
            spec = Spec.load(path)
            scene = spec.scenario.build(0)
            for group, n in scene.left_out.items():
                note(args, f"{path}: {group}: {n} actor{'s' if n > 1 else ''} left out at seed 0 (always too "
                           "close to the ego or another actor after 8 draws)")
            print(f"{path}: ok (scenario {spec.scenario.name}, {spec.scenario.duration:g} s, "
                  f"{len(scene.actors)} actors at seed 0)")
    if bad:
        print(f"{bad} problem{'s' if bad > 1 else ''} in {len(args.names)} file{'s' if len(args.names) > 1 else ''}")
        return 2
    return 0
