//! Rendered images: RGBA in f64 (associated colour over the background, or with a transparent
//! background), PNG export with the preset embedded as a text chunk, and image comparison metrics.

use std::path::Path;

/// Keyword of the PNG text chunk that carries the preset JSON.
pub const PNG_PRESET_KEY: &str = "volstudio-preset";
/// Keyword of the PNG text chunk that carries the volume's name.
pub const PNG_VOLUME_KEY: &str = "volstudio-volume";

#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    pub width: usize,
    pub height: usize,
    /// Row-major from the top; RGB associated with A (A = 1 over an opaque background).
    pub pixels: Vec<[f64; 4]>,
}

impl Image {
    /// 8-bit straight RGBA (colours clamped to [0, 1]; emission above 1 saturates).
    pub fn to_rgba8(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.pixels.len() * 4);
        for p in &self.pixels {
            let a = p[3].clamp(0.0, 1.0);
            let straight = |c: f64| if a > 1e-6 { (c / a).clamp(0.0, 1.0) } else { 0.0 };
            let q = |v: f64| (v * 255.0 + 0.5).floor().clamp(0.0, 255.0) as u8;
            out.extend([q(straight(p[0])), q(straight(p[1])), q(straight(p[2])), q(a)]);
        }
        out
    }

    /// True if every channel of every pixel is finite.
    pub fn is_finite(&self) -> bool {
        self.pixels.iter().all(|p| p.iter().all(|c| c.is_finite()))
    }

    /// Writes a PNG atomically ([`crate::atomic_write`]), with text chunks.
    pub fn save_png(&self, path: &Path, text: &[(&str, &str)]) -> std::io::Result<()> {
        crate::atomic_write::write_atomic(path, |f| {
            let mut enc = png::Encoder::new(f, self.width as u32, self.height as u32);
            enc.set_color(png::ColorType::Rgba);
            enc.set_depth(png::BitDepth::Eight);
            for (k, v) in text {
                enc.add_itxt_chunk(k.to_string(), v.to_string())
                    .map_err(std::io::Error::other)?;
            }
            let mut w = enc.write_header().map_err(std::io::Error::other)?;
            w.write_image_data(&self.to_rgba8()).map_err(std::io::Error::other)?;
            w.finish().map_err(std::io::Error::other)
        })
    }
}

/// Reads the text chunks of a PNG (for restoring a preset from a screenshot).
pub fn png_text(path: &Path) -> std::io::Result<Vec<(String, String)>> {
    let f = std::fs::File::open(path)?;
    let dec = png::Decoder::new(std::io::BufReader::new(f));
    let reader = dec.read_info().map_err(std::io::Error::other)?;
    let info = reader.info();
    let mut out: Vec<(String, String)> = info
        .uncompressed_latin1_text
        .iter()
        .map(|t| (t.keyword.clone(), t.text.clone()))
        .collect();
    for t in &info.utf8_text {
        if let Ok(s) = t.get_text() {
            out.push((t.keyword.clone(), s));
        }
    }
    Ok(out)
}

/// Error statistics of `a` against a reference `b` over the RGB channels (values compared as
/// rendered, not clamped).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImageError {
    pub rmse: f64,
    pub max_abs: f64,
    pub mean_abs: f64,
    /// The 99th percentile of per-pixel max-channel absolute error.
    pub p99: f64,
    /// Peak signal-to-noise ratio in dB for a peak of 1.
    pub psnr: f64,
}

pub fn compare(a: &Image, b: &Image) -> ImageError {
    assert_eq!((a.width, a.height), (b.width, b.height), "compare: image sizes differ");
    let mut se = 0.0;
    let mut sa = 0.0;
    let mut mx = 0.0f64;
    let mut per: Vec<f64> = Vec::with_capacity(a.pixels.len());
    for (p, q) in a.pixels.iter().zip(&b.pixels) {
        let mut pm = 0.0f64;
        for c in 0..3 {
            let d = (p[c] - q[c]).abs();
            se += d * d;
            sa += d;
            pm = pm.max(d);
        }
        mx = mx.max(pm);
        per.push(pm);
    }
    per.sort_by(|x, y| x.total_cmp(y));
    let n = (a.pixels.len() * 3).max(1) as f64;
    let rmse = (se / n).sqrt();
    let p99 = per
        .get(((per.len() as f64 * 0.99) as usize).min(per.len().saturating_sub(1)))
        .copied()
        .unwrap_or(0.0);
    ImageError {
        rmse,
        max_abs: mx,
        mean_abs: sa / n,
        p99,
        psnr: if rmse > 0.0 {
            -20.0 * rmse.log10()
        } else {
            f64::INFINITY
        },
    }
}
