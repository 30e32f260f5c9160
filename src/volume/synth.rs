//! Built-in phantoms `synth:NAME[:N]`: N³ f32 samples on [-1, 1]³ (spacing 2/(N-1)), generated in
//! parallel. Edges of the piecewise-constant phantoms are pre-antialiased over about one voxel so
//! that they render without staircase artefacts.

use super::{Volume, VolumeError, VoxelData};
use rayon::prelude::*;

/// The phantoms, with their default N.
pub const PHANTOMS: &[(&str, usize, &str)] = &[
    ("sphere", 64, "distance to the centre, f = |x|"),
    ("radial2", 64, "f = x² + y² + z²"),
    (
        "marschner-lobb",
        41,
        "the Marschner–Lobb test signal (f_M = 6, α = 0.25)",
    ),
    (
        "marschner-lobb-u8",
        256,
        "Marschner–Lobb quantised to u8 as round(ρ·255) (the benchmark scene's volume)",
    ),
    (
        "shepp-logan",
        256,
        "the 3D Shepp–Logan head phantom of Kak & Slaney, smoothed over one voxel",
    ),
    (
        "ct-head",
        256,
        "the Shepp–Logan head in Hounsfield units: air −1000, brain 40, ventricles 10, lesions 80, skull 1000",
    ),
    (
        "ct-anatomy",
        160,
        "a CT-like head in Hounsfield units, in RAS (+x right, +y anterior, +z superior): scalp 40, a skull shell 1000 with orbits, brain 35 under CSF 8, two lateral ventricles 8, eyes 15 in orbital fat −90, a nose with its airway, a neck with a spine 700",
    ),
    (
        "torus",
        128,
        "a pre-antialiased torus (R = 0.6, r = 0.25), 1 inside, 0 outside",
    ),
    (
        "tissue-bone",
        128,
        "air 0, soft tissue 0.3 (r < 0.8) around a bone core 1.0 (r < 0.4)",
    ),
    ("constant", 32, "f = 1"),
];

/// The largest N accepted (1024³ f32 is 4 GiB).
pub const MAX_N: usize = 1024;

/// Parses `NAME[:N]` and generates the phantom.
pub fn from_spec(spec: &str) -> Result<Volume, VolumeError> {
    let (name, n) = parse_spec(spec)?;
    Ok(generate(name, n).expect("phantom name checked"))
}

/// The phantom called `name`, or an error naming `path`'s NAME field and the phantoms there are.
fn phantom(name: &str, path: &str) -> Result<&'static (&'static str, usize, &'static str), VolumeError> {
    PHANTOMS.iter().find(|p| p.0 == name).ok_or_else(|| {
        let names: Vec<&str> = PHANTOMS.iter().map(|p| p.0).collect();
        VolumeError::field(path, "NAME", format!("one of {}", names.join(", ")), name)
    })
}

/// Parses `NAME[:N]`: the phantom's name and N.
pub fn parse_spec(spec: &str) -> Result<(&str, usize), VolumeError> {
    let (name, n) = match spec.split_once(':') {
        Some((a, b)) => (a, Some(b)),
        None => (spec, None),
    };
    let path = format!("synth:{spec}");
    let &(_, default_n, _) = phantom(name, &path)?;
    let n = match n {
        None => default_n,
        Some(s) => s
            .parse::<usize>()
            .ok()
            .filter(|n| (2..=MAX_N).contains(n))
            .ok_or_else(|| VolumeError::field(&path, "N", format!("an integer from 2 to {MAX_N}"), s))?,
    };
    Ok((name, n))
}

/// Generates phantom `name` at N³; `None` for an unknown name.
pub fn generate(name: &str, n: usize) -> Option<Volume> {
    generate_region(name, n, [0; 3], [n; 3])
}

/// The voxels [lo, hi) of phantom `name` at N³ (clamped to it), each exactly as
/// [`generate`] makes it, with the whole phantom's spacing and its first voxel's origin.
pub fn generate_region(name: &str, n: usize, lo: [usize; 3], hi: [usize; 3]) -> Option<Volume> {
    let hi = hi.map(|h| h.clamp(1, n));
    let lo = [0, 1, 2].map(|k| lo[k].min(hi[k] - 1));
    let d = [0, 1, 2].map(|k| hi[k] - lo[k]);
    let h = 2.0 / (n as f64 - 1.0);
    let data = sample_box(name, [n; 3], lo, hi, 1.0)?;
    let data = if name == "marschner-lobb-u8" {
        // Quantised as round(ρ·255), as VTK's benchmark scene is.
        VoxelData::U8(
            data.iter()
                .map(|&x| (x as f64 * 255.0).round().clamp(0.0, 255.0) as u8)
                .collect(),
        )
    } else {
        VoxelData::F32(data.into())
    };
    let mut v = Volume::new(format!("synth:{name}:{n}"), d, 1, data);
    v.spacing = [h; 3];
    v.origin = [-1.0; 3];
    if name == "ct-head" || name == "ct-anatomy" {
        // A CT of a head: Hounsfield units over 220 mm, so that presets made for real CTs (3D
        // Slicer's hold their opacity per millimetre) look on the phantom as on a scan.
        v.value_unit = Some("HU".into());
        v.spacing = [220.0 / (n - 1).max(1) as f64; 3];
        v.origin = [-110.0; 3];
        v.spacing_unit = Some("mm".into());
    }
    v.origin = [0, 1, 2].map(|k| v.origin[k] + lo[k] as f64 * v.spacing[k]);
    Some(v)
}

/// The samples [lo, hi) (x fastest) of phantom `name` over [−1, 1]³ sampled at `dims` (each
/// axis its own spacing 2/(d − 1)), grown by `scale` about the centre (f(x / scale));
/// `None` for an unknown name. Edges are antialiased over the coarsest axis's voxel.
fn sample_box(name: &str, dims: [usize; 3], lo: [usize; 3], hi: [usize; 3], scale: f64) -> Option<Vec<f32>> {
    let hs = dims.map(|n| 2.0 / (n.max(2) as f64 - 1.0));
    let h = hs.iter().cloned().fold(0.0, f64::max) / scale;
    let f: Box<dyn Fn(f64, f64, f64) -> f64 + Sync> = match name {
        "sphere" => Box::new(|x, y, z| (x * x + y * y + z * z).sqrt()),
        "radial2" => Box::new(|x, y, z| x * x + y * y + z * z),
        "marschner-lobb" | "marschner-lobb-u8" => Box::new(marschner_lobb),
        "shepp-logan" => Box::new(move |x, y, z| shepp_logan(x, y, z, h)),
        "ct-head" => Box::new(move |x, y, z| hounsfield(shepp_logan(x, y, z, h))),
        "ct-anatomy" => Box::new(move |x, y, z| ct_anatomy(x, y, z, h)),
        "torus" => Box::new(move |x, y, z| {
            let q = (x * x + y * y).sqrt() - 0.6;
            smooth_inside((q * q + z * z).sqrt() - 0.25, h)
        }),
        "tissue-bone" => Box::new(move |x, y, z| {
            let r = (x * x + y * y + z * z).sqrt();
            0.3 * smooth_inside(r - 0.8, h) + 0.7 * smooth_inside(r - 0.4, h)
        }),
        "constant" => Box::new(|_, _, _| 1.0),
        _ => return None,
    };
    let d = [0, 1, 2].map(|k| hi[k] - lo[k]);
    let mut data = vec![0f32; d[0] * d[1] * d[2]];
    let at = |k: usize, i: usize| (-1.0 + i as f64 * hs[k]) / scale;
    data.par_chunks_mut((d[0] * d[1]).max(1))
        .enumerate()
        .for_each(|(k, slab)| {
            let z = at(2, lo[2] + k);
            for j in 0..d[1] {
                let y = at(1, lo[1] + j);
                for i in 0..d[0] {
                    slab[i + d[0] * j] = f(at(0, lo[0] + i), y, z) as f32;
                }
            }
        });
    Some(data)
}

/// The sample types [`write_nrrd`] writes, by their names on the command line.
pub const FILE_TYPES: &[&str] = &["u8", "u16", "i16", "f32"];

/// The values a phantom's integer samples span: [`write_nrrd`] maps this range onto the type's
/// codes (Hounsfield phantoms as they are, in i16; on u16 offset by 1024, as CT stores them).
fn nominal_range(name: &str) -> (f64, f64) {
    match name {
        "ct-head" | "ct-anatomy" => (-1000.0, 1000.0),
        "sphere" => (0.0, 3f64.sqrt()),
        "radial2" => (0.0, 3.0),
        _ => (0.0, 1.0),
    }
}

/// A phantom file's shape: voxels a side and timesteps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FileShape {
    pub dims: [usize; 3],
    pub timesteps: usize,
}

/// Voxels a side [`write_nrrd`] writes at most (a 2^16 cube of u8 is 256 TiB: the disk is the
/// real limit, and it is checked as the file is written).
pub const MAX_FILE_SIDE: usize = 1 << 16;

/// Writes phantom `name` sampled at `shape` as NRRD (raw, little-endian) at `out`, streamed: a
/// few slices are generated and written at a time, never the whole volume, so a file larger than
/// memory can be made. A time series grows the phantom from half to full size linearly over its
/// timesteps (`scale(t)` = ½ + ½·t/(T − 1)). Integer types map the phantom's nominal range onto
/// their codes (`u8`, `u16`: 0 … max; `i16`: Hounsfield phantoms as they are, others onto
/// 0 … 32767). `progress(done, total)` is told after each block of slices; the file appears
/// whole or not at all. Returns the bytes written.
pub fn write_nrrd(
    name: &str,
    shape: FileShape,
    ty: &str,
    out: &std::path::Path,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<u64, VolumeError> {
    let path = out.display().to_string();
    phantom(name, &path)?;
    let FileShape { dims, timesteps } = shape;
    if let Some(&bad) = dims.iter().find(|&&d| !(2..=MAX_FILE_SIDE).contains(&d)) {
        return Err(VolumeError::field(
            &path,
            "dims",
            format!("from 2 to {MAX_FILE_SIDE} voxels a side"),
            bad,
        ));
    }
    if !(1..=MAX_FILE_SIDE).contains(&timesteps) {
        return Err(VolumeError::field(
            &path,
            "timesteps",
            format!("from 1 to {MAX_FILE_SIDE}"),
            timesteps,
        ));
    }
    let (bytes, nrrd_type) = match ty {
        "u8" => (1, "uint8"),
        "u16" => (2, "uint16"),
        "i16" => (2, "int16"),
        "f32" => (4, "float"),
        _ => return Err(VolumeError::field(&path, "type", FILE_TYPES.join(", "), ty)),
    };
    let total = dims
        .iter()
        .chain(std::iter::once(&timesteps))
        .try_fold(bytes as u64, |a, &d| a.checked_mul(d as u64))
        .ok_or_else(|| {
            VolumeError::field(
                &path,
                "dims",
                "a file of at most 2^64 bytes",
                format!("{dims:?} × {timesteps}"),
            )
        })?;
    let (lo, hi) = nominal_range(name);
    let hu = lo < 0.0;
    let encode = move |v: f32, w: &mut Vec<u8>| {
        let unit = ((v as f64 - lo) / (hi - lo)).clamp(0.0, 1.0);
        match ty {
            "u8" => w.push((unit * 255.0).round() as u8),
            "u16" if hu => w.extend((((v as f64).round() + 1024.0).clamp(0.0, 65535.0) as u16).to_le_bytes()),
            "u16" => w.extend(((unit * 65535.0).round() as u16).to_le_bytes()),
            "i16" if hu => w.extend(((v as f64).round().clamp(-32768.0, 32767.0) as i16).to_le_bytes()),
            "i16" => w.extend(((unit * 32767.0).round() as i16).to_le_bytes()),
            _ => w.extend(v.to_le_bytes()),
        }
    };
    let spacing = dims.map(|n| 2.0 / (n as f64 - 1.0));
    let mut header = format!(
        "NRRD0004\n# volstudio synth {name} --dims {},{},{}{} --type {ty}\n# samples: {}\ntype: {nrrd_type}\nendian: little\nencoding: raw\n",
        dims[0],
        dims[1],
        dims[2],
        if timesteps > 1 { format!(",{timesteps}") } else { String::new() },
        match (ty, hu) {
            ("f32", _) => "the phantom's values".to_string(),
            ("u16", true) => "Hounsfield units + 1024".to_string(),
            ("i16", true) => "Hounsfield units".to_string(),
            _ => format!("codes over the values {lo} … {hi:.4}"),
        }
    );
    if timesteps > 1 {
        header += &format!(
            "dimension: 4\nsizes: {} {} {} {timesteps}\nkinds: domain domain domain time\nspacings: {} {} {} nan\n",
            dims[0], dims[1], dims[2], spacing[0], spacing[1], spacing[2]
        );
    } else {
        header += &format!(
            "dimension: 3\nsizes: {} {} {}\nspacings: {} {} {}\n",
            dims[0], dims[1], dims[2], spacing[0], spacing[1], spacing[2]
        );
    }
    header += "space origin: (-1,-1,-1)\n";
    // A comment pads the header to a multiple of 64 bytes, so that the samples start aligned and
    // a reader can map them (`volume::Samples`).
    let pad = (64 - (header.len() + 3) % 64) % 64;
    header += &format!("#{}\n\n", " ".repeat(pad));
    // A block of slices at a time: some 32 MiB of f32 samples, at least one slice.
    let slice = dims[0] * dims[1];
    let block = ((8usize << 20) / slice.max(1)).clamp(1, dims[2]);
    let steps = timesteps * dims[2].div_ceil(block);
    let mut done = 0;
    crate::atomic_write::write_atomic(out, |w| {
        w.write_all(header.as_bytes())?;
        let mut buf = Vec::with_capacity(block * slice * bytes);
        for t in 0..timesteps {
            let scale = if timesteps > 1 {
                0.5 + 0.5 * t as f64 / (timesteps - 1) as f64
            } else {
                1.0
            };
            for z0 in (0..dims[2]).step_by(block) {
                let z1 = (z0 + block).min(dims[2]);
                let v = sample_box(name, dims, [0, 0, z0], [dims[0], dims[1], z1], scale).expect("name checked");
                buf.clear();
                for x in v {
                    encode(x, &mut buf);
                }
                w.write_all(&buf)?;
                done += 1;
                progress(done, steps);
            }
        }
        Ok(())
    })
    .map_err(|e| VolumeError::field(&path, "file", "a file written whole", e.to_string()))?;
    Ok(header.len() as u64 + total)
}

/// The Marschner–Lobb signal (SPEC §8.1), range [0, 1].
pub fn marschner_lobb(x: f64, y: f64, z: f64) -> f64 {
    const FM: f64 = 6.0;
    const ALPHA: f64 = 0.25;
    let r = (x * x + y * y).sqrt();
    let rho_r = (2.0 * std::f64::consts::PI * FM * (std::f64::consts::PI * r / 2.0).cos()).cos();
    ((1.0 - (std::f64::consts::PI * z / 2.0).sin()) + ALPHA * (1.0 + rho_r)) / (2.0 * (1.0 + ALPHA))
}

/// Analytic gradient of [`marschner_lobb`] (SPEC §8.1), with the r = 0 limit.
pub fn marschner_lobb_gradient(x: f64, y: f64, z: f64) -> [f64; 3] {
    use std::f64::consts::PI;
    const FM: f64 = 6.0;
    const ALPHA: f64 = 0.25;
    let r = (x * x + y * y).sqrt();
    // sin(π r / 2) / r → π/2 as r → 0.
    let sinc = if r < 1e-12 { PI / 2.0 } else { (PI * r / 2.0).sin() / r };
    let k = ALPHA / (2.0 * (1.0 + ALPHA)) * PI * PI * FM * (2.0 * PI * FM * (PI * r / 2.0).cos()).sin() * sinc;
    [k * x, k * y, -(PI / 2.0) * (PI * z / 2.0).cos() / (2.0 * (1.0 + ALPHA))]
}

/// How far inside an axis-aligned ellipsoid (centre `c`, semi-axes `a`) a point is, as an
/// approximate signed distance (negative inside): (|(p − c)/a| − 1) times the shortest semi-axis.
fn ellipsoid(p: [f64; 3], c: [f64; 3], a: [f64; 3]) -> f64 {
    let q = ((p[0] - c[0]) / a[0]).powi(2) + ((p[1] - c[1]) / a[1]).powi(2) + ((p[2] - c[2]) / a[2]).powi(2);
    (q.sqrt() - 1.0) * a[0].min(a[1]).min(a[2])
}

/// The `ct-anatomy` phantom: tissues laid over each other from the outside in, each edge a
/// two-voxel smoothstep, in Hounsfield units. Built so that every illustration technique has
/// something to show: a skin surface with a nose and orbits for silhouettes and halos, a skull
/// shell that a see-through skin reveals, a brain with ventricles inside it for boundary and
/// distance colour.
fn ct_anatomy(x: f64, y: f64, z: f64, h: f64) -> f64 {
    let p = [x, y, z];
    let inside = |d: f64| smooth_inside(d, h);
    let mut f = -1000.0;
    let over = |f: &mut f64, w: f64, v: f64| *f += (v - *f) * w;
    // The neck below the head, with the spine in it.
    let neck = {
        let r = ((x / 0.3).powi(2) + ((y + 0.08) / 0.34).powi(2)).sqrt() - 1.0;
        (r * 0.3).max(z + 0.35).max(-0.98 - z)
    };
    over(&mut f, inside(neck), 40.0);
    let spine = {
        let r = (x * x + (y + 0.22).powi(2)).sqrt() - 0.07;
        r.max(z + 0.2).max(-0.98 - z)
    };
    over(&mut f, inside(spine), 700.0);
    // The head: scalp and face.
    let head = ellipsoid(p, [0.0, 0.0, 0.15], [0.6, 0.74, 0.78]);
    over(&mut f, inside(head), 40.0);
    // The nose, and its airway opening under it.
    let nose = ellipsoid(p, [0.0, 0.7, -0.05], [0.075, 0.14, 0.2]);
    over(&mut f, inside(nose), 40.0);
    let airway = ellipsoid(p, [0.0, 0.66, -0.12], [0.035, 0.16, 0.09]);
    over(&mut f, inside(airway), -1000.0);
    // The skull: a shell between two ellipsoids, open where the orbits are.
    let outer = ellipsoid(p, [0.0, -0.02, 0.2], [0.54, 0.66, 0.68]);
    let inner = ellipsoid(p, [0.0, -0.02, 0.2], [0.49, 0.61, 0.63]);
    over(&mut f, inside(outer), 1000.0);
    over(&mut f, inside(inner), 8.0);
    // Orbits (fat) with the eyes, breaking through the skull's front.
    for s in [-1.0, 1.0] {
        let orbit = ellipsoid(p, [0.2 * s, 0.55, 0.12], [0.13, 0.14, 0.11]);
        over(&mut f, inside(orbit), -90.0);
        let eye = ellipsoid(p, [0.2 * s, 0.6, 0.12], [0.085, 0.085, 0.085]);
        over(&mut f, inside(eye), 15.0);
    }
    // The brain under a layer of CSF, and the lateral ventricles in it.
    let brain = ellipsoid(p, [0.0, -0.02, 0.22], [0.46, 0.58, 0.59]);
    over(&mut f, inside(brain), 35.0);
    for s in [-1.0, 1.0] {
        let v = ellipsoid(p, [0.1 * s, -0.02, 0.3], [0.055, 0.3, 0.11]);
        over(&mut f, inside(v), 8.0);
    }
    f
}

/// 1 well inside, 0 well outside, a C1 smoothstep across `d = 0` of width two voxels `h`
/// (`d` is a signed distance, negative inside).
fn smooth_inside(d: f64, h: f64) -> f64 {
    let t = (0.5 - d / (2.0 * h)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// The ellipsoids of Kak & Slaney's 3D Shepp–Logan phantom: centre (x, y, z), semi-axes (a, b, c),
/// rotation φ about z in degrees, and the density added inside.
pub const SHEPP_LOGAN: [([f64; 3], [f64; 3], f64, f64); 10] = [
    ([0.0, 0.0, 0.0], [0.69, 0.92, 0.9], 0.0, 2.0),
    ([0.0, -0.0184, 0.0], [0.6624, 0.874, 0.88], 0.0, -0.98),
    ([-0.22, 0.0, -0.25], [0.41, 0.16, 0.21], 108.0, -0.02),
    ([0.22, 0.0, -0.25], [0.31, 0.11, 0.22], 72.0, -0.02),
    ([0.0, 0.35, -0.25], [0.21, 0.25, 0.5], 0.0, 0.01),
    ([0.0, 0.1, -0.25], [0.046, 0.046, 0.046], 0.0, 0.01),
    ([-0.08, -0.65, -0.25], [0.046, 0.023, 0.02], 0.0, 0.01),
    ([0.06, -0.65, -0.25], [0.046, 0.023, 0.02], 90.0, 0.01),
    ([0.06, -0.105, 0.625], [0.056, 0.04, 0.1], 90.0, 0.02),
    ([0.0, 0.1, 0.625], [0.056, 0.056, 0.1], 0.0, -0.02),
];

/// Maps Shepp–Logan densities to plausible Hounsfield units, piecewise linearly (keeps the
/// antialiased edges): 0 → −1000 (air), 0.98 → 0, 1.0 → 10 (CSF), 1.02 → 40 (brain),
/// 1.04 → 80 (lesions), 2 → 1000 (bone).
fn hounsfield(d: f64) -> f64 {
    const P: [(f64, f64); 6] = [
        (0.0, -1000.0),
        (0.98, 0.0),
        (1.0, 10.0),
        (1.02, 40.0),
        (1.04, 80.0),
        (2.0, 1000.0),
    ];
    if d <= P[0].0 {
        return P[0].1;
    }
    for w in P.windows(2) {
        if d <= w[1].0 {
            return w[0].1 + (w[1].1 - w[0].1) * (d - w[0].0) / (w[1].0 - w[0].0);
        }
    }
    P[5].1 + (d - 2.0) * 1000.0
}

fn shepp_logan(x: f64, y: f64, z: f64, h: f64) -> f64 {
    let mut f = 0.0;
    for &(c, ax, phi, rho) in &SHEPP_LOGAN {
        let (s, co) = phi.to_radians().sin_cos();
        let (dx, dy, dz) = (x - c[0], y - c[1], z - c[2]);
        let u = [dx * co + dy * s, -dx * s + dy * co, dz];
        let q = (u[0] / ax[0]).powi(2) + (u[1] / ax[1]).powi(2) + (u[2] / ax[2]).powi(2);
        let min_axis = ax[0].min(ax[1]).min(ax[2]);
        let outer = 1.0 + 2.0 * h / min_axis;
        if q >= outer * outer {
            continue;
        }
        let rho_n = q.sqrt();
        let inside = if rho_n < 0.5 {
            1.0
        } else {
            // First-order signed distance to the surface: (ρ - 1) / |∇ρ|.
            let g = [u[0] / (ax[0] * ax[0]), u[1] / (ax[1] * ax[1]), u[2] / (ax[2] * ax[2])];
            let gn = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt() / rho_n;
            smooth_inside((rho_n - 1.0) / gn, h)
        };
        f += rho * inside;
    }
    f
}
