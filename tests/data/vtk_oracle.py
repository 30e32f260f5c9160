#!/usr/bin/env python3
"""VTK's own evaluation of the peers' transfer functions, the oracle for volstudio's import:
tests/data/vtk_oracle.json. Computed once with VTK's Python wheel and committed with this script.

  pip install vtk   # 9.7.2 made the committed file
  python3 tests/data/vtk_oracle.py ../shared/data/peer_presets

For every 3D Slicer preset (presets.xml): the scalar opacity (vtkPiecewiseFunction) and the colour
(vtkColorTransferFunction, RGB space, as Slicer builds them) at N evenly spaced values from 5 %
below the first point to 5 % above the last. For ParaView maps in each colour space (RGB, Lab,
HSV, Diverging): the colour over the map's range. For hand-made functions with midpoints and
sharpnesses: opacity and colour in each space. Values are rounded to 1e-7 (the test's tolerance
is 1e-4). x_i = lo + (hi - lo) * i / (n - 1), as the test computes it.
"""
import json, sys
from pathlib import Path
import vtk

N_SLICER, N_PARAVIEW, N_SHAPED = 101, 161, 241
SPACES = {"RGB": "SetColorSpaceToRGB", "Lab": "SetColorSpaceToLab", "CIELAB": "SetColorSpaceToLab",
          "HSV": "SetColorSpaceToHSV", "Diverging": "SetColorSpaceToDiverging"}


def r(x):
    return round(x, 7)


def grid(lo, hi, n):
    return [lo + (hi - lo) * i / (n - 1) for i in range(n)]


def nodes(s, w):
    v = [float(t) for t in s.split()[1:]]
    return [v[i:i + w] for i in range(0, len(v), w)]


def slicer(path):
    import xml.etree.ElementTree as ET
    out = []
    for e in ET.parse(path).getroot().iter("VolumeProperty"):
        op, col = nodes(e.get("scalarOpacity"), 2), nodes(e.get("colorTransfer"), 4)
        pwf, ctf = vtk.vtkPiecewiseFunction(), vtk.vtkColorTransferFunction()
        for x, a in op:
            pwf.AddPoint(x, a)
        for x, *c in col:
            ctf.AddRGBPoint(x, *c)
        xs = [p[0] for p in op + col]
        lo, hi = min(xs), max(xs)
        lo, hi = lo - 0.05 * (hi - lo), hi + 0.05 * (hi - lo)
        g = grid(lo, hi, N_SLICER)
        out.append({"name": e.get("name"), "lo": lo, "hi": hi, "n": N_SLICER,
                    "opacity": [r(pwf.GetValue(x)) for x in g],
                    "color": [[r(c) for c in ctf.GetColor(x)] for x in g]})
    return out


def paraview(path):
    maps = json.loads(Path(path).read_text())
    want = {"RGB": 4, "Lab": 6, "HSV": 3, "Diverging": 6}
    out = []
    for m in maps:
        space = m.get("ColorSpace", "RGB")
        if "RGBPoints" not in m or want.get(space, 0) == 0:
            continue
        want[space] -= 1
        p = m["RGBPoints"]
        ctf = vtk.vtkColorTransferFunction()
        getattr(ctf, SPACES[space])()
        for i in range(0, len(p), 4):
            ctf.AddRGBPoint(*p[i:i + 4])
        lo, hi = p[0], p[-4]
        out.append({"name": m["Name"], "space": space, "lo": lo, "hi": hi, "n": N_PARAVIEW,
                    "color": [[r(c) for c in ctf.GetColor(x)] for x in grid(lo, hi, N_PARAVIEW)]})
    return out


def shaped():
    # (x, y, midpoint, sharpness): every regime of VTK's segment shaping.
    op = [[0.0, 0.1, 0.5, 0.0], [1.0, 0.9, 0.2, 0.0], [2.0, 0.2, 0.8, 0.3], [3.0, 0.7, 0.5, 0.7],
          [4.0, 0.0, 0.35, 1.0], [5.0, 1.0, 0.5, 0.5], [6.0, 0.4, 0.5, 0.0]]
    col = [[0.0, 0.23, 0.30, 0.75, 0.5, 0.0], [1.5, 0.87, 0.87, 0.87, 0.3, 0.4],
           [3.0, 0.71, 0.02, 0.15, 0.6, 0.0], [4.5, 0.1, 0.8, 0.2, 0.5, 0.995],
           [6.0, 0.95, 0.9, 0.1, 0.5, 0.0]]
    pwf = vtk.vtkPiecewiseFunction()
    for x, y, m, s in op:
        pwf.AddPoint(x, y, m, s)
    lo, hi = -0.5, 6.5
    g = grid(lo, hi, N_SHAPED)
    res = {"opacity_points": op, "color_points": col, "lo": lo, "hi": hi, "n": N_SHAPED,
           "opacity": [r(pwf.GetValue(x)) for x in g], "color": {}}
    for space in ["RGB", "Lab", "HSV", "Diverging"]:
        ctf = vtk.vtkColorTransferFunction()
        getattr(ctf, SPACES[space])()
        for x, cr, cg, cb, m, s in col:
            ctf.AddRGBPoint(x, cr, cg, cb, m, s)
        res["color"][space] = [[r(c) for c in ctf.GetColor(x)] for x in g]
    return res


def main(peer):
    peer = Path(peer)
    out = {"vtk": vtk.vtkVersion.GetVTKVersion(),
           "slicer": slicer(peer / "slicer/presets.xml"),
           "paraview": paraview(peer / "paraview_colormaps/ColorMaps.json"),
           "shaped": shaped()}
    dst = Path(__file__).with_name("vtk_oracle.json")
    dst.write_text(json.dumps(out, separators=(",", ":")) + "\n")
    print(f"{dst}: {len(out['slicer'])} Slicer presets, {len(out['paraview'])} ParaView maps, VTK {out['vtk']}")


if __name__ == "__main__":
    main(sys.argv[1])
