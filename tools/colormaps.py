#!/usr/bin/env python3
"""Builds src/transfer/colormaps.json, the colour maps built into volstudio, from their sources:

- matplotlib's perceptual maps (viridis, inferno, magma, plasma, cividis, turbo): the published
  256-entry tables in matplotlib's `_cm_listed` module (van der Walt & Smith 2015; Nuñez et al.
  2018 for cividis; Mikhailov 2019 for turbo), display sRGB, interpolated in VTK's RGB
  (sRGB-encoded components, as matplotlib interpolates them);
- every map of ParaView's list with `RGBPoints` (x, r, g, b on the map's own range), with its
  `ColorSpace` and `NanColor`, from the copy vtk.js ships
  (`Rendering/Core/ColorTransferFunction/ColorMaps.json.js`, BSD-3, ParaView's
  `Remoting/Views/ColorMaps.json`).

Run: pip install matplotlib; npm pack @kitware/vtk.js@37.4.3; tar xzf kitware-vtk.js-37.4.3.tgz
     python3 tools/colormaps.py package/Rendering/Core/ColorTransferFunction/ColorMaps.json.js

Values are written as they stand in the sources (no rounding), so the tables are exact.
"""
import json, re, sys
from pathlib import Path

import matplotlib
from matplotlib import _cm_listed

SPACES = {"RGB": "vtk-rgb", "Lab": "vtk-lab", "CIELAB": "vtk-lab", "HSV": "vtk-hsv", "Diverging": "vtk-diverging"}


def main(vtkjs):
    text = Path(vtkjs).read_text()
    inner = re.search(r'JSON\.parse\((".*")\)', text, re.S).group(1)
    paraview = json.loads(json.loads(inner))
    maps = [{"name": "grey", "source": "volstudio", "space": "vtk-rgb", "points": [[0, 0, 0, 0], [1, 1, 1, 1]]}]
    for name in ["viridis", "inferno", "magma", "plasma", "cividis", "turbo"]:
        table = getattr(_cm_listed, f"_{name}_data")
        assert len(table) == 256, name
        maps.append({
            "name": name,
            "source": f"matplotlib {matplotlib.__version__} (_cm_listed._{name}_data, 256 entries)",
            "space": "vtk-rgb",
            "points": [[i / 255, *c] for i, c in enumerate(table)],
        })
    for e in paraview:
        if "RGBPoints" not in e:
            continue
        p = e["RGBPoints"]
        m = {
            "name": e["Name"],
            "source": "ParaView ColorMaps.json (vtk.js 37.4.3)",
            "space": SPACES[e.get("ColorSpace", "RGB")],
            "points": [p[i:i + 4] for i in range(0, len(p), 4)],
        }
        if "NanColor" in e:
            m["nan"] = e["NanColor"][:3]
        maps.append(m)
    out = Path(__file__).resolve().parent.parent / "src/transfer/colormaps.json"
    out.write_text(json.dumps(maps, separators=(",", ":")) + "\n")
    print(f"{out}: {len(maps)} maps")


if __name__ == "__main__":
    main(sys.argv[1])
