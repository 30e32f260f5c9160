#!/usr/bin/env bash
# Makes re-encoded and compressed copies of one 16-bit DICOM image, one per transfer syntax, with
# Debian's dcmtk, gdcm and ImageMagick (apt-get install dcmtk libgdcm-tools imagemagick). The
# tests run it into a temporary folder; nothing it writes is committed.
#
#   tests/data/dicom_fixtures.sh SOURCE.dcm OUT_DIR     (writes OUT_DIR/NAME/image.dcm)
#
# From the source (16-bit): implicit, big-endian, deflated, jpeg-lossless-sv1 (1.2.840.10008.1.2.4.70),
# jpeg-lossless (.57), jpeg-ls (.80), rle (.5), jpeg2000 (.90, lossless).
# From an 8-bit copy (8bit.dcm, the source windowed to 0…255 by dcm2pnm): 8bit-jpeg-baseline (.50),
# 8bit-jpeg-extended (.51), 8bit-jpeg-ls-near (.81, NEAR=2), 8bit-jpeg2000-lossy (.91),
# 8bit-jpeg2000, 8bit-rle, 8bit-jpeg-lossless, and header edits of the 8-bit copy:
# 8bit-monochrome1 (PhotometricInterpretation MONOCHROME1), 8bit-highbit (BitsStored 4, HighBit 7),
# 8bit-padding (PixelPaddingValue 0).
set -euo pipefail
src=$1
out=$2
mkdir -p "$out"
q() { "$@" >/dev/null 2>&1 || { echo "failed: $*" >&2; exit 1; }; }
q dcmconv +ti "$src" "$out/implicit.dcm"
q dcmconv +tb "$src" "$out/big-endian.dcm"
q dcmconv +td "$src" "$out/deflated.dcm"
q dcmcjpeg +e1 "$src" "$out/jpeg-lossless-sv1.dcm"
q dcmcjpeg +el "$src" "$out/jpeg-lossless.dcm"
q dcmcjpls "$src" "$out/jpeg-ls.dcm"
q dcmcrle "$src" "$out/rle.dcm"
q gdcmconv --j2k "$src" "$out/jpeg2000.dcm"

tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
q dcm2pnm --write-8-bit-pnm --min-max-window "$src" "$tmp/a.pgm"
q convert "$tmp/a.pgm" -depth 8 "$tmp/b.pgm"
q gdcmimg "$tmp/b.pgm" "$out/8bit.dcm"
e="$out/8bit.dcm"
q dcmcjpeg +eb "$e" "$out/8bit-jpeg-baseline.dcm"
q dcmcjpeg +ee "$e" "$out/8bit-jpeg-extended.dcm"
q dcmcjpeg +el "$e" "$out/8bit-jpeg-lossless.dcm"
q dcmcjpls +en +md 2 "$e" "$out/8bit-jpeg-ls-near.dcm"
q dcmcrle "$e" "$out/8bit-rle.dcm"
q gdcmconv --j2k "$e" "$out/8bit-jpeg2000.dcm"
q gdcmconv --j2k --lossy -q 40 "$e" "$out/8bit-jpeg2000-lossy.dcm"
cp "$e" "$out/8bit-monochrome1.dcm"
q dcmodify -nb -m "(0028,0004)=MONOCHROME1" "$out/8bit-monochrome1.dcm"
cp "$e" "$out/8bit-highbit.dcm"
q dcmodify -nb -m "(0028,0101)=4" -m "(0028,0102)=7" "$out/8bit-highbit.dcm"
cp "$e" "$out/8bit-padding.dcm"
q dcmodify -nb -i "(0028,0120)=0" "$out/8bit-padding.dcm"
# One folder per fixture, so that each opens as itself.
for f in "$out"/*.dcm; do
  d="${f%.dcm}"
  mkdir -p "$d"
  mv "$f" "$d/image.dcm"
done
