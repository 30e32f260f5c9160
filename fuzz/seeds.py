#!/usr/bin/env python3
"""Writes the fuzz targets' seed corpora (fuzz/corpus/TARGET/) from small pieces of
../shared/data: real headers cut down to 8^3 voxels with the matching slice of their samples, real
small files whole, and the DICOM fixtures of tests/data/dicom_fixtures.sh. Nothing here is
committed; run.sh calls it.

    fuzz/seeds.py SHARED_DATA_DIR CORPUS_DIR [DICOM_FIXTURES_DIR]
"""
import gzip
import json
import os
import re
import struct
import sys
import zlib

SPLIT = b"\0--volstudio-split--\0"


def main():
    data, corpus = sys.argv[1], sys.argv[2]
    fixtures = sys.argv[3] if len(sys.argv) > 3 else None
    seeds = {}

    def add(target, name, payload):
        seeds.setdefault(target, []).append((name, payload))

    def read(rel, n=None):
        with open(os.path.join(data, rel), "rb") as f:
            return f.read() if n is None else f.read(n)

    # NRRD: nucleon's detached header cut to 8^3, attached and detached; the DWI header (gzip).
    nrrd = read("voreen_nucleon/nucleon.nrrd").decode()
    small = re.sub(r"sizes: .*", "sizes: 8 8 8", nrrd)
    samples = read("voreen_nucleon/nucleon.raw", 512)
    detached = re.sub(r"datafile: .*", "data file: data.raw", small).encode()
    add("nrrd", "nucleon-detached", detached + SPLIT + samples)
    attached = re.sub(r"datafile: .*\n", "", small).encode() + b"\n" + samples
    add("nrrd", "nucleon-attached", attached)
    gz = re.sub(r"datafile: .*\n", "", small).replace("encoding: raw", "encoding: gzip").encode()
    add("nrrd", "nucleon-gzip", gz + b"\n" + gzip.compress(samples))
    dwi = read("slicer_dwi_nhdr/multishell-DWI-451dir.nhdr").decode(errors="replace")
    dwi = re.sub(r"data file: .*", "data file: data.raw", dwi)
    add("nrrd", "dwi-header", dwi.encode()[:4096])

    # MetaImage: HeadMRVolume cut to 8^3 (raw), frogtissue's header over a zlib stream.
    mhd = read("vtk_headmrvolume/HeadMRVolume.mhd").decode()
    mhd = re.sub(r"DimSize = .*", "DimSize = 8 8 8", mhd)
    add("metaimage", "headmr-detached",
        re.sub(r"ElementDataFile = .*", "ElementDataFile = data.raw", mhd).encode()
        + SPLIT + read("vtk_headmrvolume/HeadMRVolume.raw", 512))
    local = re.sub(r"ElementDataFile = .*", "ElementDataFile = LOCAL", mhd).encode() + b"\n"
    add("metaimage", "headmr-local", local + read("vtk_headmrvolume/HeadMRVolume.raw", 512))
    frog = read("vtk_frogtissue/frogtissue.mhd").decode()
    frog = re.sub(r"DimSize = .*", "DimSize = 8 8 8", frog)
    z = zlib.compress(read("vtk_headmrvolume/HeadMRVolume.raw", 512))
    frog = re.sub(r"CompressedDataSize = .*", f"CompressedDataSize = {len(z)}", frog)
    frog = re.sub(r"ElementDataFile = .*", "ElementDataFile = LOCAL", frog)
    add("metaimage", "frog-zlib", frog.encode() + b"\n" + z)

    # NIfTI: the GE reference header cut to 8x8x2x1 with its first samples, plain and gzipped.
    nii = bytearray(read("dcmqa_ge_epi_dicom/ref_dcm2niix/GE_Brain_Routine_2.nii"))
    vox = int(struct.unpack_from("<f", nii, 108)[0])
    struct.pack_into("<8h", nii, 40, 4, 8, 8, 2, 1, 1, 1, 1)
    cut = bytes(nii[:vox]) + bytes(nii[vox:vox + 8 * 8 * 2 * 2])
    add("nifti", "ge-plain", b"\0" + cut)
    add("nifti", "ge-gzip", b"\1" + cut)

    # DICOM: two real files and every fixture syntax.
    add("dicom", "cthead40", read("slicer_cthead_dicom/CTHead40.dcm"))
    add("dicom", "ge-epi-0001", read("dcmqa_ge_epi_dicom/dicom/0001.dcm"))
    if fixtures and os.path.isdir(fixtures):
        for name in sorted(os.listdir(fixtures)):
            p = os.path.join(fixtures, name, "image.dcm")
            if os.path.isfile(p):
                with open(p, "rb") as f:
                    add("dicom", name, f.read())

    # Legacy VTK: ironProt's header cut to 8^3.
    vtk = read("vtk_ironprot/ironProt.vtk", 400)
    head_end = vtk.index(b"LOOKUP_TABLE default\n") + len(b"LOOKUP_TABLE default\n")
    head = vtk[:head_end].replace(b"DIMENSIONS 68 68 68", b"DIMENSIONS 8 8 8")
    head = head.replace(b"POINT_DATA 314432", b"POINT_DATA 512")
    add("vtk", "ironprot", head + read("vtk_ironprot/ironProt.vtk")[head_end:head_end + 512])
    ascii_ = head.replace(b"BINARY", b"ASCII") + b" ".join(str(i % 256).encode() for i in range(512))
    add("vtk", "ironprot-ascii", ascii_)

    # VTI: hydrogen's header over a new 8^3 zlib-compressed Float32 array, and raw-appended.
    vti = read("vtk_hydrogen/hydrogen.vti", 1200).decode(errors="replace")
    hdr = vti[:vti.index("<DataArray")]
    hdr = hdr.replace("0 63 0 63 0 63", "0 7 0 7 0 7")
    values = struct.pack("<512f", *[i / 511 for i in range(512)])
    block = zlib.compress(values)
    import base64
    head = base64.b64encode(struct.pack("<4I", 1, len(values), len(values), len(block)))
    body = head + base64.b64encode(block)
    doc = (hdr + '<DataArray type="Float32" Name="p" format="binary">' + body.decode()
           + "</DataArray></PointData><CellData></CellData></Piece></ImageData></VTKFile>\n")
    add("vti", "hydrogen-8", doc.encode())
    plain = (hdr.replace(' compressor="vtkZLibDataCompressor"', "")
             + '<DataArray type="Float32" Name="p" format="appended" offset="0"/>'
             + "</PointData></Piece></ImageData>"
             + '<AppendedData encoding="raw">_' )
    add("vti", "appended-raw", plain.encode() + struct.pack("<I", len(values)) + values
        + b"</AppendedData></VTKFile>\n")

    # SLC: neghip whole (156 kB, the smallest real one).
    add("slc", "neghip", read("vtk_neghip/neghip.slc"))

    # vtk.js: LIDC2's index cut to 8^3 over a gzipped piece of its samples.
    idx = json.loads(read("vtkjs_lidc2_ct/LIDC2.vti/index.json"))
    arr = idx["pointData"]["arrays"][0]["data"]
    arr["size"] = 512
    arr["ref"]["id"] = "data.bin"
    idx["extent"] = [0, 7, 0, 7, 0, 7]
    with gzip.open(os.path.join(data, "vtkjs_lidc2_ct/LIDC2.vti/data",
                                "b1ad142a1ebc80f957fcdc329e876d51.gz")) as f:
        piece = f.read(4096)[:512]
    add("vtkjs", "lidc2-raw", json.dumps(idx).encode() + SPLIT + piece)

    # Voreen .dat: nucleon cut to 8^3.
    dat = read("voreen_nucleon/nucleon.dat").decode()
    dat = dat.replace("nucleon.raw", "data.raw").replace("41 41 41", "8 8 8")
    add("voreen", "nucleon", dat.encode() + SPLIT + read("voreen_nucleon/nucleon.raw", 512))

    # PNG / TIFF slices: made by ImageMagick from a Stanford CT slice, if it is installed.
    import shutil
    import subprocess
    import tempfile
    if shutil.which("convert"):
        with tempfile.TemporaryDirectory() as t:
            raw = read("stanford_cthead/CThead.50")
            pgm = os.path.join(t, "s.pgm")
            with open(pgm, "wb") as f:
                f.write(b"P5 256 256 65535\n" + raw[:256 * 256 * 2])
            for ext, opts in [("png", []), ("tif", []), ("png8", ["-depth", "8"])]:
                out = os.path.join(t, "s." + ext.rstrip("8"))
                subprocess.run(["convert", pgm, "-resize", "16x16"] + opts + [out], check=True)
                with open(out, "rb") as f:
                    add("image", "cthead50-" + ext, f.read())

    # Presets: every preset the project ships.
    here = os.path.dirname(os.path.abspath(__file__))
    pdir = os.path.join(here, "..", "presets")
    for name in sorted(os.listdir(pdir)):
        if name.endswith(".json"):
            with open(os.path.join(pdir, name), "rb") as f:
                add("preset", name[:-5], f.read())

    for target, items in seeds.items():
        d = os.path.join(corpus, target)
        os.makedirs(d, exist_ok=True)
        for name, payload in items:
            with open(os.path.join(d, "seed-" + name), "wb") as f:
                f.write(payload)
    print(" ".join(f"{t}:{len(v)}" for t, v in sorted(seeds.items())))


if __name__ == "__main__":
    main()
