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

`--fronts` measures equal-accuracy fronts instead of one setting: both renderers' steps swept
(8, 6, 4, 3, 2, 1, 0.5, 0.25 voxels), each image's PSNR against that renderer's own converged image
(step 1/16), each setting's median frame time, interleaved setting by setting and round by round,
at every --sizes, flat and shaded. It prints each front, the time ratio at equal PSNR (log time
interpolated linearly in PSNR along each renderer's Pareto front) at 35, 40 and 45 dB and at equal
step, and the PSNR of VTK's converged image against ours; it plots the fronts (--plot).

    python3 benches/vtk_compare.py --fronts --rounds 3 --frames 5 --sizes 512x512,1024x1024 \
        --plot docs/vtk-fronts.png --json docs/vtk-fronts.json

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
        self.mapper, self.spacing = m, s
        volume = vtk.vtkVolume()
        volume.SetMapper(m)
        volume.SetProperty(prop)
        self.ren = vtk.vtkRenderer()
        self.ren.AddVolume(volume)
        if shaded:
            # The preset's headlight. VTK's own (automatic) light has ambient colour (0, 0, 0), so its
            # shader adds no ambient term at all (vtkEncodedGradientShader: Ka·I·ambient colour);
            # ours adds ambient·c. Without this VTK's shaded image was 29 % darker than ours.
            light = vtk.vtkLight()
            light.SetLightTypeToHeadlight()
            light.SetAmbientColor(1, 1, 1)
            light.SetIntensity(preset["shading"]["lights"][0]["intensity"])
            self.ren.AddLight(light)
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

    def set_step(self, step_voxels):
        step = step_voxels * self.spacing
        self.mapper.SetSampleDistance(step)
        if hasattr(self.mapper, "SetInteractiveSampleDistance"):
            self.mapper.SetInteractiveSampleDistance(step)

    def image(self):
        """The preset's own view as float RGB in [0, 1], top row first (VTK's window is 8-bit)."""
        self.azimuth = self.camera["azimuth_deg"]
        self.place()
        self.win.Render()
        w2i = vtk.vtkWindowToImageFilter()
        w2i.SetInput(self.win)
        w2i.ReadFrontBufferOff()
        w2i.SetInputBufferTypeToRGB()
        w2i.Update()
        out = w2i.GetOutput()
        w, h, _ = out.GetDimensions()
        a = numpy_support.vtk_to_numpy(out.GetPointData().GetScalars()).reshape(h, w, -1)[::-1, :, :3]
        return a.astype(np.float64) / 255.0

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


def ours_point(args, volume, size, shaded, step, frames, image_path=None):
    """volstudio at one step: (median GPU time, median frame time, device), and its first frame
    (the preset's view) as float RGB when image_path is given."""
    cmd = [args.volstudio, "bench", volume, "--preset", args.preset, "--size", size, "--frames", str(frames), "--turn", str(args.turn), "--json",
           "--set", f"quality.step_voxels={step}", "--set", f"quality.early_termination={args.ours_termination}"]
    if shaded:
        cmd += ["--set", 'shading.model="blinn-phong"']
    for s in args.set:
        cmd += ["--set", s]
    if image_path:
        cmd += ["--image", image_path]
    out = subprocess.run(cmd, capture_output=True, text=True)
    if out.returncode != 0:
        sys.exit(f"volstudio bench failed ({' '.join(cmd)}):\n{out.stderr}")
    j = json.loads(out.stdout)
    img = None
    if image_path:
        w, h = map(int, size.split("x"))
        img = np.fromfile(image_path, dtype="<f4").reshape(h, w, 4)[:, :, :3].astype(np.float64)
    return j["median_gpu_s"] or j["median_frame_s"], j["median_frame_s"], j["device"], img


def psnr(a, b):
    mse = float(np.mean((np.clip(a, 0, 1) - np.clip(b, 0, 1)) ** 2))
    return float("inf") if mse == 0 else 10 * math.log10(1.0 / mse)


def pareto(points):
    """The Pareto front of (psnr, time) points: ascending PSNR, each cheaper than every more
    accurate point after it."""
    front = []
    for p, t in sorted(points, key=lambda x: (-x[0], x[1])):
        if not front or t < front[-1][1]:
            front.append((p, t))
    return front[::-1]


def time_at(front, target):
    """The time to reach `target` dB on a front: log time interpolated linearly in PSNR between
    the front's neighbours; None where the front never reaches it."""
    if not front or front[-1][0] < target:
        return None
    if front[0][0] >= target:
        return front[0][1]
    for (p0, t0), (p1, t1) in zip(front, front[1:]):
        if p0 <= target <= p1:
            w = (target - p0) / (p1 - p0) if p1 > p0 else 1.0
            return math.exp(math.log(t0) + w * (math.log(t1) - math.log(t0)))
    return None


def fronts(args, preset):
    import tempfile
    volume = f"synth:marschner-lobb-u8:{args.n}"
    steps = [float(x) for x in args.steps.split(",")]
    targets = [float(x) for x in args.targets.split(",")]
    results = {"date": time.strftime("%Y-%m-%d"), "vtk": vtk.vtkVersion.GetVTKVersion(), "volume": volume, "preset": args.preset,
               "steps": steps, "converged_step": args.converged, "rounds": args.rounds, "frames": args.frames, "cases": []}
    tmp = tempfile.mkdtemp()
    for size in args.sizes.split(","):
        width, height = map(int, size.split("x"))
        for shaded in (False, True):
            label = f"{'shaded' if shaded else 'flat'}, {size}"
            print(f"== {label}", file=sys.stderr)
            scene = VtkScene(preset, args.n, width, height, args.mapper, shaded, args.converged)
            vtk_ref = scene.image()
            _, _, device, ours_ref = ours_point(args, volume, size, shaded, args.converged, 1, os.path.join(tmp, "ref.f32"))
            case = {"case": label, "shaded": shaded, "size": size, "device": device, "vtk_vs_ours_converged_db": psnr(vtk_ref, ours_ref),
                    "vtk": {str(s): {"times": []} for s in steps}, "ours": {str(s): {"times": [], "frame_times": []} for s in steps}}
            for s in steps:
                scene.set_step(s)
                case["vtk"][str(s)]["psnr"] = psnr(scene.image(), vtk_ref)
                _, _, _, img = ours_point(args, volume, size, shaded, s, 1, os.path.join(tmp, "img.f32"))
                case["ours"][str(s)]["psnr"] = psnr(img, ours_ref)
            for r in range(args.rounds):
                # Interleaved: each step's VTK frames, then volstudio's, the steps in turn (rotated
                # a round, so that no step always follows the same one).
                order = steps[r % len(steps):] + steps[:r % len(steps)]
                for s in order:
                    scene.set_step(s)
                    scene.azimuth = scene.camera["azimuth_deg"]
                    case["vtk"][str(s)]["times"].append(scene.frames(args.frames, args.turn))
                    g, f, _, _ = ours_point(args, volume, size, shaded, s, args.frames)
                    case["ours"][str(s)]["times"].append(g)
                    case["ours"][str(s)]["frame_times"].append(f)
                print(f"  round {r + 1} done", file=sys.stderr)
            for who in ("vtk", "ours"):
                for s in steps:
                    e = case[who][str(s)]
                    e["median_s"] = statistics.median(e["times"])
                case[who + "_front"] = pareto([(case[who][str(s)]["psnr"], case[who][str(s)]["median_s"]) for s in steps])
            case["at_psnr"] = {}
            for db in targets:
                tv, to = time_at(case["vtk_front"], db), time_at(case["ours_front"], db)
                case["at_psnr"][str(db)] = {"vtk_s": tv, "ours_s": to, "ratio": (to / tv) if (tv and to) else None}
            case["at_step"] = {str(s): case["ours"][str(s)]["median_s"] / case["vtk"][str(s)]["median_s"] for s in steps}
            results["cases"].append(case)
            report_case(case, steps, targets)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)
    if args.plot:
        plot_fronts(results, args.plot)


def report_case(case, steps, targets):
    print(f"### {case['case']}")
    print()
    print(f"volstudio: {case['device']}. VTK's converged image against ours: {case['vtk_vs_ours_converged_db']:.1f} dB.")
    print()
    print("| step (voxels) | " + " | ".join(f"{s:g}" for s in steps) + " |")
    print("|---|" + "---|" * len(steps))
    for who, name in (("vtk", "VTK"), ("ours", "volstudio")):
        print(f"| {name} | " + " | ".join(f"{case[who][str(s)]['psnr']:.1f} dB {case[who][str(s)]['median_s']:.3f} s" for s in steps) + " |")
    print(f"| volstudio / VTK at equal step | " + " | ".join(f"{case['at_step'][str(s)]:.2f}" for s in steps) + " |")
    print()
    print("| PSNR | VTK | volstudio | ratio |")
    print("|---|---|---|---|")
    for db in targets:
        e = case["at_psnr"][str(db)]
        f = lambda x: f"{x:.3f} s" if x else "never"
        print(f"| {db:g} dB | {f(e['vtk_s'])} | {f(e['ours_s'])} | {e['ratio']:.2f} |" if e["ratio"] else f"| {db:g} dB | {f(e['vtk_s'])} | {f(e['ours_s'])} | — |")
    print()
    sys.stdout.flush()


def plot_fronts(results, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    cases = results["cases"]
    fig, axes = plt.subplots(1, len(cases), figsize=(4.2 * len(cases), 3.8), squeeze=False)
    for ax, case in zip(axes[0], cases):
        for who, name, colour in (("vtk", f"VTK {results['vtk']} fixed point", "tab:blue"), ("ours", "volstudio (lavapipe)", "tab:red")):
            pts = [(case[who][str(s)]["psnr"], case[who][str(s)]["median_s"], s) for s in results["steps"]]
            ax.scatter([p for p, _, _ in pts], [t for _, t, _ in pts], color=colour, s=12)
            for p, t, s in pts:
                ax.annotate(f"{s:g}", (p, t), fontsize=6, color=colour, xytext=(2, 2), textcoords="offset points")
            fr = case[who + "_front"]
            ax.plot([p for p, _ in fr], [t for _, t in fr], color=colour, label=name)
        for db in (35, 40, 45):
            ax.axvline(db, color="0.85", lw=0.8, zorder=0)
        ax.set_yscale("log")
        ax.set_xlabel("PSNR against its own converged image (dB)")
        ax.set_ylabel("median frame time (s)")
        ax.set_title(case["case"], fontsize=9)
        ax.legend(fontsize=7)
    fig.suptitle(f"bench-ml, {results['volume']}: equal-accuracy fronts ({results['date']}; labels: step in voxels)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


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
    ap.add_argument("--fronts", action="store_true", help="sweep both renderers' steps and compare their equal-accuracy fronts")
    ap.add_argument("--steps", default="8,6,4,3,2,1,0.5,0.25", help="--fronts: the steps (voxels) swept")
    ap.add_argument("--converged", type=float, default=1.0 / 16.0, help="--fronts: the step of each renderer's converged image")
    ap.add_argument("--sizes", default="512x512,1024x1024", help="--fronts: image sizes")
    ap.add_argument("--targets", default="35,40,45", help="--fronts: PSNRs (dB) at which to compare times")
    ap.add_argument("--json", default=None, help="--fronts: write every figure here")
    ap.add_argument("--plot", default=None, help="--fronts: plot the fronts into this PNG")
    args = ap.parse_args()
    preset = json.load(open(args.preset))
    if args.fronts:
        fronts(args, preset)
        return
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
