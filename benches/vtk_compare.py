#!/usr/bin/env python3
"""volstudio against VTK's volume mappers on the bench-ml scene, side by side in one run.

The issue's VTK figures were measured on another machine; a ratio means something only where both
renderers ran on the same machine at the same time. This script builds the scene of
presets/bench-ml.json in VTK (Marschner-Lobb sampled at N^3 on [-1, 1]^3, quantised to u8 as
round(rho * 255); the preset's colour and opacity points, opacity unit distance, camera, shading
coefficients and step) and, round after round, times VTK's mapper in this process and
`volstudio bench` in a subprocess, one after the other, so that both see the same machine.

    pip install vtk numpy            # VTK 9.7 wheels come with an EGL/OSMesa fallback: no display needed
    cargo build --release
    python3 benches/vtk_compare.py --rounds 5 --size 512x512
    python3 benches/vtk_compare.py --rounds 5 --size 512x512 --shaded --ours-step 1.5

Times: VTK's is the wall time of RenderWindow.Render() (its fixed-point ray caster renders on the
CPU threads and draws the image); volstudio's the GPU time from timestamp queries and the frame
time with the readback. Each is the median of the frames of one round, the camera turning by
--turn degrees a frame as in the issue. The table gives the range over rounds and the ratio of
volstudio's time to VTK's within each round.
"""
import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time

import numpy as np
import vtk
from vtk.util import numpy_support


def marschner_lobb_u8(n):
    """The volume of `synth:marschner-lobb-u8:N` (src/volume/synth.rs): x fastest."""
    c = -1.0 + (2.0 / (n - 1)) * np.arange(n)
    z, y, x = np.meshgrid(c, c, c, indexing="ij")
    r = np.sqrt(x * x + y * y)
    rho = ((1 - np.sin(np.pi * z / 2)) + 0.25 * (1 + np.cos(2 * np.pi * 6 * np.cos(np.pi * r / 2)))) / 2.5
    return np.clip(np.round(rho * 255), 0, 255).astype(np.uint8)


class VtkScene:
    def __init__(self, preset, n, width, height, mapper, shaded, step_voxels):
        u8 = marschner_lobb_u8(n)
        s = 2.0 / (n - 1)
        img = vtk.vtkImageData()
        img.SetDimensions(n, n, n)
        img.SetSpacing(s, s, s)
        img.SetOrigin(-1, -1, -1)
        img.GetPointData().SetScalars(numpy_support.numpy_to_vtk(u8.ravel(), deep=True, array_type=vtk.VTK_UNSIGNED_CHAR))
        t = preset["transfer"]["one_d"]
        ctf = vtk.vtkColorTransferFunction()
        for k in t["color"]:
            ctf.AddRGBPoint(k["value"], *k["color"])
        otf = vtk.vtkPiecewiseFunction()
        for k in t["opacity"]:
            otf.AddPoint(k["value"], k["opacity"])
        prop = vtk.vtkVolumeProperty()
        prop.SetColor(ctf)
        prop.SetScalarOpacity(otf)
        prop.SetScalarOpacityUnitDistance(t["opacity_unit_distance"])
        prop.SetInterpolationTypeToLinear()
        if shaded:
            sh = preset["shading"]
            prop.ShadeOn()
            prop.SetAmbient(sh["ambient"])
            prop.SetDiffuse(sh["diffuse"])
            prop.SetSpecular(sh["specular"])
            prop.SetSpecularPower(sh["specular_power"])
        step = step_voxels * s
        if mapper == "fixed":
            m = vtk.vtkFixedPointVolumeRayCastMapper()
            m.SetSampleDistance(step)
            m.SetInteractiveSampleDistance(step)
            m.SetImageSampleDistance(1.0)
            m.SetMinimumImageSampleDistance(1.0)
            m.SetMaximumImageSampleDistance(1.0)
        else:
            m = vtk.vtkGPUVolumeRayCastMapper()
            m.SetSampleDistance(step)
        m.AutoAdjustSampleDistancesOff()
        m.SetInputData(img)
        volume = vtk.vtkVolume()
        volume.SetMapper(m)
        volume.SetProperty(prop)
        self.ren = vtk.vtkRenderer()
        self.ren.AddVolume(volume)
        self.ren.SetBackground(*preset["background"])
        self.win = vtk.vtkRenderWindow()
        self.win.SetOffScreenRendering(1)
        self.win.AddRenderer(self.ren)
        self.win.SetSize(width, height)
        self.camera = preset["camera"]
        self.azimuth = self.camera["azimuth_deg"]
        self.place()
        self.win.Render()  # the first frame: upload and set-up, not timed

    def place(self):
        """The camera of src/render/camera.rs: eye = target + distance·(cos e cos a, cos e sin a, sin e), z up."""
        c = self.camera
        a, e = math.radians(self.azimuth), math.radians(c["elevation_deg"])
        d, tg = c["distance"], c["target"]
        cam = self.ren.GetActiveCamera()
        cam.SetFocalPoint(*tg)
        cam.SetPosition(tg[0] + d * math.cos(e) * math.cos(a), tg[1] + d * math.cos(e) * math.sin(a), tg[2] + d * math.sin(e))
        cam.SetViewUp(0, 0, 1)
        cam.SetViewAngle(c["fov_y_deg"])
        self.ren.ResetCameraClippingRange()

    def frames(self, count, turn):
        times = []
        for _ in range(count):
            self.azimuth += turn
            self.place()
            t0 = time.perf_counter()
            self.win.Render()
            times.append(time.perf_counter() - t0)
        return statistics.median(times)

    def save(self, path):
        w2i = vtk.vtkWindowToImageFilter()
        w2i.SetInput(self.win)
        w2i.ReadFrontBufferOff()
        w2i.Update()
        png = vtk.vtkPNGWriter()
        png.SetFileName(path)
        png.SetInputConnection(w2i.GetOutputPort())
        png.Write()


def ours(args, volume):
    cmd = [args.volstudio, "bench", volume, "--preset", args.preset, "--size", args.size, "--frames", str(args.frames), "--turn", str(args.turn), "--json",
           "--set", f"quality.step_voxels={args.ours_step}", "--set", f"quality.early_termination={args.ours_termination}"]
    if args.shaded:
        cmd += ["--set", 'shading.model="blinn-phong"']
    for s in args.set:
        cmd += ["--set", s]
    out = subprocess.run(cmd, capture_output=True, text=True)
    if out.returncode != 0:
        sys.exit(f"volstudio bench failed ({' '.join(cmd)}):\n{out.stderr}")
    j = json.loads(out.stdout)
    return j["median_gpu_s"], j["median_frame_s"], j["device"]


def span(xs, fmt="{:.3f}"):
    return fmt.format(min(xs)) if min(xs) == max(xs) else (fmt + "–" + fmt).format(min(xs), max(xs))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--preset", default="presets/bench-ml.json")
    ap.add_argument("--n", type=int, default=256, help="volume size N^3 (the issue's 256)")
    ap.add_argument("--size", default="512x512")
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--turn", type=float, default=36.0)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--mapper", default="fixed", choices=["fixed", "gpu"], help="VTK's fixed-point CPU ray caster (its fastest here) or its GPU ray caster")
    ap.add_argument("--shaded", action="store_true", help="Blinn-Phong with the preset's coefficients, in both")
    ap.add_argument("--vtk-step", type=float, default=None, help="VTK's step in voxels (default: the preset's)")
    ap.add_argument("--ours-step", type=float, default=4.0, help="volstudio's step in voxels (flat bench-ml measures 45.7 dB at 4 at 512x512; shaded, use 1.5: 40.7 dB)")
    ap.add_argument("--ours-termination", type=float, default=0.01, help="volstudio's early ray termination threshold")
    ap.add_argument("--set", action="append", default=[], help="more `volstudio bench --set` overrides")
    ap.add_argument("--volstudio", default=os.path.join("target", "release", "volstudio"))
    ap.add_argument("--png", default=None, help="save VTK's first frame here, to look at beside `volstudio render`")
    args = ap.parse_args()
    preset = json.load(open(args.preset))
    width, height = map(int, args.size.split("x"))
    vtk_step = args.vtk_step if args.vtk_step is not None else preset["quality"]["step_voxels"]
    volume = f"synth:marschner-lobb-u8:{args.n}"
    scene = VtkScene(preset, args.n, width, height, args.mapper, args.shaded, vtk_step)
    if args.png:
        scene.save(args.png)
    rows = []
    device = ""
    for r in range(args.rounds):
        v = scene.frames(args.frames, args.turn)
        g, f, device = ours(args, volume)
        rows.append((v, g, f))
        print(f"round {r + 1}: VTK {v:.4f} s, volstudio GPU {g:.4f} s, frame {f:.4f} s, ratio {g / v:.3f} (GPU) {f / v:.3f} (frame)", file=sys.stderr)
    vt = [x[0] for x in rows]
    print(f"scene      {volume}, {args.preset}, {args.size}, {'shaded' if args.shaded else 'flat'}, {args.frames} frames turning {args.turn}° a round, {args.rounds} rounds interleaved")
    print(f"VTK        {vtk.vtkVersion.GetVTKVersion()} {'vtkFixedPointVolumeRayCastMapper' if args.mapper == 'fixed' else 'vtkGPUVolumeRayCastMapper'}, step {vtk_step} voxel")
    print(f"volstudio  {device}; step {args.ours_step} voxel, early termination {args.ours_termination}" + "".join(f", --set {s}" for s in args.set))
    print()
    print("| renderer | median s a frame (range over rounds) | ratio to VTK in the same round |")
    print("|---|---|---|")
    print(f"| VTK {args.mapper} | {span(vt)} | 1 |")
    print(f"| volstudio, GPU time | {span([x[1] for x in rows])} | {span([x[1] / x[0] for x in rows], '{:.2f}')} |")
    print(f"| volstudio, frame time | {span([x[2] for x in rows])} | {span([x[2] / x[0] for x in rows], '{:.2f}')} |")
    print()
    print(f"rounds within the goal (at most half VTK's time): {sum(x[1] <= 0.5 * x[0] for x in rows)} of {len(rows)} in GPU time, {sum(x[2] <= 0.5 * x[0] for x in rows)} of {len(rows)} in frame time")


if __name__ == "__main__":
    main()
