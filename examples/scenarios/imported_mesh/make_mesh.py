"""Write kiosk.obj, the mesh imported_mesh.toml places in the scene (run once; the file is small).

A newspaper kiosk: a 2.4 x 1.8 x 2.6 m box with a roof overhang, made with trimesh and written as
Wavefront OBJ. Any mesh trimesh reads (.obj, .glb, .stl, .ply) works the same way in a spec.

    python examples/scenarios/imported_mesh/make_mesh.py [OUT.obj]   # default: kiosk.obj beside this file
"""
import sys
from pathlib import Path

import trimesh

body = trimesh.creation.box(extents=(2.4, 1.8, 2.4))
body.apply_translation((0.0, 0.0, 1.2))
roof = trimesh.creation.box(extents=(3.0, 2.4, 0.2))
roof.apply_translation((0.0, 0.0, 2.5))
kiosk = trimesh.util.concatenate([body, roof])
out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).with_name("kiosk.obj")
kiosk.export(out)
print(f"wrote {out} ({len(kiosk.faces)} triangles)")
