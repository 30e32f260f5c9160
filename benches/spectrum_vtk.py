#!/usr/bin/env python3
"""volstudio's contour spectrum against VTK's FlyingEdges3D, side by side in one run.

The issue's goal: A, V and G at 256 isovalues of the 256^3 sphere, as a whole `volstudio spectrum`
process, in no more time than VTK takes for area and volume at 16 isovalues; and the component
count within 2x of A, V and G alone. Timings on a shared 2-core machine drift by tens of per cent
from minute to minute, so each round times every contender one after the other, and the ratios
are taken within a round.

VTK's side: the same field as `synth:sphere:256` (src/volume/synth.rs: f = |x| over [-1, 1]^3,
spacing 2/255, stored as f32), then for each of the isovalues volstudio would use at K = 16
(evenly spaced over the value range, ends included) vtkFlyingEdges3D extracts the isosurface and
vtkMassProperties gives its area and enclosed volume, on every core (vtkSMPTools). Only that is
timed, not building the array; volstudio's time is the whole process (start, building the
phantom, its statistics, the spectrum, the JSON). The areas of both at the 16 isovalues are
compared as a check that both computed the same thing (marching cubes and the tetrahedral
interpolant differ by the discretisation, well under 1 %).

    pip install vtk numpy        # a benchmark dependency only
    cargo build --release
    python3 benches/spectrum_vtk.py --rounds 5
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import time

import numpy as np
import vtk
from vtk.util import numpy_support


def sphere(n):
    """synth:sphere:N, x fastest (the array is indexed [z, y, x])."""
    c = (-1.0 + (2.0 / (n - 1)) * np.arange(n)).astype(np.float64)
    z, y, x = np.meshgrid(c, c, c, indexing="ij")
    return np.sqrt(x * x + y * y + z * z).astype(np.float32)


def image(field, n):
    img = vtk.vtkImageData()
    img.SetDimensions(n, n, n)
    s = 2.0 / (n - 1)
    img.SetSpacing(s, s, s)
    img.SetOrigin(-1.0, -1.0, -1.0)
    arr = numpy_support.numpy_to_vtk(field.ravel(order="C"), deep=True)
    arr.SetName("f")
    img.GetPointData().SetScalars(arr)
    return img


def vtk_spectrum(img, isovalues):
    """Area and enclosed volume of each isosurface, one FlyingEdges3D extraction each."""
    out = []
    for w in isovalues:
        fe = vtk.vtkFlyingEdges3D()
        fe.SetInputData(img)
        fe.SetValue(0, float(w))
        fe.ComputeNormalsOff()
        fe.ComputeGradientsOff()
        fe.ComputeScalarsOff()
        fe.Update()
        poly = fe.GetOutput()
        if poly.GetNumberOfPolys() == 0:
            out.append((0.0, 0.0))
            continue
        mp = vtk.vtkMassProperties()
        mp.SetInputData(poly)
        mp.Update()
        out.append((mp.GetSurfaceArea(), mp.GetVolume()))
    return out


def ours(exe, n, k, components):
    args = [exe, "spectrum", f"synth:sphere:{n}", "--isovalues", str(k), "--json"]
    if not components:
        args.append("--no-components")
    t = time.perf_counter()
    res = subprocess.run(args, check=True, capture_output=True, text=True)
    return time.perf_counter() - t, json.loads(res.stdout)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--n", type=int, default=256)
    ap.add_argument("--isovalues", type=int, default=256, help="volstudio's K")
    ap.add_argument("--vtk-isovalues", type=int, default=16, help="VTK's K")
    ap.add_argument("--exe", default=os.path.join(os.path.dirname(__file__), "..", "target", "release", "volstudio"))
    ap.add_argument("--json", help="write the rounds here")
    a = ap.parse_args()

    field = sphere(a.n)
    img = image(field, a.n)
    lo, hi = float(field.min()), float(field.max())
    kv = a.vtk_isovalues
    ws = [lo + (hi - lo) * i / (kv - 1) for i in range(kv)] if kv > 1 else [0.5 * (lo + hi)]
    threads = vtk.vtkSMPTools.GetEstimatedNumberOfThreads()
    print(f"VTK {vtk.vtkVersion.GetVTKVersion()} ({vtk.vtkSMPTools.GetBackend()}, {threads} threads); "
          f"sphere {a.n}^3 f32; VTK K = {kv}, volstudio K = {a.isovalues}; {os.cpu_count()} cores")

    rounds = []
    for r in range(a.rounds):
        t = time.perf_counter()
        theirs = vtk_spectrum(img, ws)
        t_vtk = time.perf_counter() - t
        t_avg, s = ours(a.exe, a.n, a.isovalues, False)
        t_all, _ = ours(a.exe, a.n, a.isovalues, True)
        rounds.append({"vtk": t_vtk, "avg": t_avg, "components": t_all})
        print(f"round {r + 1}: VTK {kv} isovalues {t_vtk:.3f} s | volstudio {a.isovalues} A,V,G {t_avg:.3f} s "
              f"(x{t_avg / t_vtk:.2f} of VTK) | with components {t_all:.3f} s (x{t_all / t_avg:.2f} of A,V,G)")
        sys.stdout.flush()

    # The check: the same isovalues through volstudio (K = kv) against VTK's areas.
    _, small = ours(a.exe, a.n, kv, False)
    worst = 0.0
    for (area_vtk, _), area, w in zip(theirs, small["area"], small["isovalues"]):
        if area_vtk > 0 and area > 0 and lo < w < hi * 0.5:
            worst = max(worst, abs(area - area_vtk) / area_vtk)
    print(f"areas at VTK's isovalues inside the cube: largest relative difference {worst:.2e}")

    med = {key: statistics.median(x[key] for x in rounds) for key in rounds[0]}
    ratio_vtk = statistics.median(x["avg"] / x["vtk"] for x in rounds)
    ratio_comp = statistics.median(x["components"] / x["avg"] for x in rounds)
    print()
    print("| contender | median of rounds | ratio (median of per-round ratios) |")
    print("|---|---|---|")
    print(f"| VTK FlyingEdges3D + MassProperties, A and V at {kv} isovalues | {med['vtk']:.3f} s | 1 |")
    print(f"| volstudio spectrum --no-components, A, V, G at {a.isovalues} isovalues (whole process) "
          f"| {med['avg']:.3f} s | {ratio_vtk:.2f}x of VTK |")
    print(f"| volstudio spectrum, with components (whole process) | {med['components']:.3f} s "
          f"| {ratio_comp:.2f}x of A, V, G |")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"rounds": rounds, "area_difference": worst}, f, indent=1)


if __name__ == "__main__":
    main()
