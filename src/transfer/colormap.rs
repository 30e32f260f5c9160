//! The colour maps built into volstudio, from their published tables (`colormaps.json`, made by
//! `tools/colormaps.py`; licences in `colormaps-LICENSE.md`): grey; matplotlib's perceptual maps
//! (viridis, inferno, magma, plasma, cividis, turbo) from their 256-entry tables; and every map of
//! ParaView's list that has `RGBPoints` (Moreland's "Cool to Warm" among them), each in its own
//! colour space, so that it interpolates as it does in ParaView.

use super::{ColorPoint, ColorSpace, TransferFunction1D};
use serde::Deserialize;
use std::sync::OnceLock;

/// A colour map: display (sRGB-encoded) colours at positions on the map's own range.
#[derive(Clone, Debug, PartialEq, Deserialize)]
pub struct Colormap {
    pub name: String,
    /// Where the table comes from.
    pub source: String,
    /// The space its colours interpolate in.
    pub space: ColorSpace,
    /// (x, r, g, b), sorted by x; r, g, b display values in [0, 1].
    pub points: Vec<[f64; 4]>,
    /// The colour of NaN samples, where the map names one.
    #[serde(default)]
    pub nan: Option<[f64; 3]>,
}

const TABLES: &str = include_str!("colormaps.json");

/// Every built-in map, in menu order: grey, the matplotlib maps, then ParaView's list.
pub fn all() -> &'static [Colormap] {
    static MAPS: OnceLock<Vec<Colormap>> = OnceLock::new();
    MAPS.get_or_init(|| {
        // The table is part of the build and tested; a failure here is a build defect.
        serde_json::from_str(TABLES).expect("src/transfer/colormaps.json is a list of colour maps")
    })
}

/// A name in lower case without spaces or punctuation, as the command line takes it.
pub fn plain(name: &str) -> String {
    name.chars()
        .filter(|c| c.is_alphanumeric())
        .flat_map(char::to_lowercase)
        .collect()
}

/// The map of this name (compared [`plain`]), if any.
pub fn by_name(name: &str) -> Option<&'static Colormap> {
    let p = plain(name);
    all().iter().find(|m| plain(&m.name) == p)
}

/// The map the studio and `tf suggest` start with.
pub fn default_map() -> &'static Colormap {
    by_name("viridis").unwrap_or(&all()[0])
}

impl Colormap {
    /// The span of its positions.
    pub fn span(&self) -> (f64, f64) {
        let lo = self.points.first().map_or(0.0, |p| p[0]);
        let hi = self.points.last().map_or(1.0, |p| p[0]);
        (lo, hi)
    }

    /// Its colour points with positions mapped from its own range onto data values [lo, hi],
    /// colours decoded to linear RGB.
    pub fn color_points(&self, lo: f64, hi: f64) -> Vec<ColorPoint> {
        let (a, b) = self.span();
        let span = if hi > lo { hi - lo } else { 1.0 };
        let width = if b > a { b - a } else { 1.0 };
        let mut out: Vec<ColorPoint> = Vec::with_capacity(self.points.len());
        for p in &self.points {
            let q = ColorPoint::new(
                lo + span * (p[0] - a) / width,
                [p[1], p[2], p[3]].map(super::vtk_color::decode),
            );
            // A second point at the same position replaces the first, as VTK's AddRGBPoint does.
            match out.last_mut() {
                Some(last) if last.value == q.value => *last = q,
                _ => out.push(q),
            }
        }
        out
    }

    /// Sets `tf`'s colour points to this map over data values [lo, hi], and its colour space.
    pub fn apply(&self, tf: &mut TransferFunction1D, lo: f64, hi: f64) {
        tf.color = self.color_points(lo, hi);
        tf.color_space = self.space;
    }

    /// The map's colour (linear RGB) at fraction `t` ∈ [0, 1] of its range.
    pub fn at(&self, t: f64) -> [f64; 3] {
        let tf = TransferFunction1D {
            color: self.color_points(0.0, 1.0),
            color_space: self.space,
            ..TransferFunction1D::default()
        };
        tf.color_at(t)
    }
}
