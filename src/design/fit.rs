//! Transfer functions that follow the data. A preset records the value range its functions were
//! designed on (`transfer.data_range`; presets older than the field take the span of their
//! points); a volume of another range gets the functions rescaled linearly onto its own, as
//! ParaView's "rescale to data range" does — except where the preset and the volume carry the
//! same calibrated unit (a CT preset in Hounsfield units on a CT in Hounsfield units stays put).

use crate::render::params::RenderParams;
use crate::transfer::{DataRange, Remap};
use crate::volume::Volume;

/// Which range a fit maps the functions onto.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FitTarget {
    /// The volume's whole value range (its least to its greatest finite value).
    Data,
    /// The 1st to the 99th percentile of its values: outliers (a scanner's padding, a few hot
    /// voxels) do not squeeze the function.
    Percentile,
}

/// What following a volume did.
#[derive(Clone, Debug, PartialEq)]
pub enum Followed {
    /// The functions were mapped from one range onto the other.
    Rescaled(Remap),
    /// Both are in this calibrated unit: nothing moved.
    SameUnit(String),
    /// The ranges already agree (within 1 % of the span): nothing moved.
    Fits,
    /// The functions have no range to map from (fewer than two distinct values), or the volume
    /// is constant: nothing moved.
    NoRange,
}

/// Ranges within this fraction of the span count as equal: a phantom generated at another size,
/// or a volume resampled, need not move the points.
const SAME_RANGE: f64 = 0.01;

/// The volume's value range, in data units.
pub fn data_range(vol: &Volume) -> (f64, f64) {
    (vol.stats.min, vol.stats.max)
}

/// The `q`-th and `1 − q`-th quantiles of timestep 0's finite values, from a 4096-bin histogram,
/// interpolated within the bin (so within 1/4096 of the range).
pub fn percentile_range(vol: &Volume, q: f64) -> (f64, f64) {
    let h = crate::volume::histogram::histogram_1d(vol, 0, 4096);
    let total = h.total() as f64;
    if !(total > 0.0) || !(h.hi > h.lo) {
        return (h.lo, h.hi);
    }
    let width = (h.hi - h.lo) / h.counts.len() as f64;
    let at = |target: f64| {
        let mut below = 0.0;
        for (i, &c) in h.counts.iter().enumerate() {
            let c = c as f64;
            if below + c >= target && c > 0.0 {
                return h.lo + width * (i as f64 + (target - below) / c);
            }
            below += c;
        }
        h.hi
    };
    let (lo, hi) = (at(q * total), at((1.0 - q) * total));
    if hi > lo {
        (lo, hi)
    } else {
        (h.lo, h.hi)
    }
}

/// The range `target` names on `vol`.
pub fn target_range(vol: &Volume, target: FitTarget) -> (f64, f64) {
    match target {
        FitTarget::Data => data_range(vol),
        FitTarget::Percentile => percentile_range(vol, 0.01),
    }
}

/// The range the functions were designed on: the recorded one, else the span of the 1D
/// function's points and the 2D widgets together.
pub fn design_range(p: &RenderParams) -> Option<(f64, f64)> {
    if let Some(r) = &p.transfer.data_range {
        return Some((r.lo, r.hi));
    }
    let spans = [p.transfer.one_d.knot_span(), p.transfer.two_d.knot_span()];
    spans.into_iter().flatten().reduce(|a, b| (a.0.min(b.0), a.1.max(b.1)))
}

/// Maps every value the classification holds (the 1D points, the 2D widgets, the isosurface
/// model's isovalue) by `m`, and records `to` (with `unit`) as the design range.
pub fn apply(p: &mut RenderParams, m: &Remap, unit: Option<String>) {
    p.transfer.one_d.remap(m);
    p.transfer.two_d.remap(m);
    p.optics.isovalue = m.value(p.optics.isovalue);
    p.transfer.data_range = Some(DataRange {
        lo: m.to.0,
        hi: m.to.1,
        unit,
    });
}

/// Maps the functions from their design range onto `to`; the map, or `None` where either range
/// is empty.
pub fn fit_to(p: &mut RenderParams, to: (f64, f64), unit: Option<String>) -> Option<Remap> {
    let m = Remap::new(design_range(p)?, to)?;
    apply(p, &m, unit);
    Some(m)
}

/// Fits the functions to `vol`'s range that `target` names, recording its unit (a "Fit" button,
/// `--fit-tf`); the map, or `None` where either range is empty.
pub fn fit_volume(p: &mut RenderParams, vol: &Volume, target: FitTarget) -> Option<Remap> {
    fit_to(p, target_range(vol, target), vol.value_unit.clone())
}

/// Records `vol`'s range and unit as the functions' design range (a function made on it:
/// followed, or suggested); a constant volume records nothing.
pub fn record(p: &mut RenderParams, vol: &Volume) {
    let (lo, hi) = data_range(vol);
    if hi > lo {
        p.transfer.data_range = Some(DataRange {
            lo,
            hi,
            unit: vol.value_unit.clone(),
        });
    }
}

/// Makes the functions follow a volume just opened (or a preset just loaded onto one): rescaled
/// from their design range onto the volume's, unless both carry the same calibrated unit or the
/// ranges agree. Afterwards the recorded range is the volume's, so a save records what the
/// function was designed on.
pub fn follow(p: &mut RenderParams, vol: &Volume) -> Followed {
    let to = data_range(vol);
    if let (Some(r), Some(u)) = (&p.transfer.data_range, &vol.value_unit) {
        if r.unit.as_deref() == Some(u.as_str()) {
            record(p, vol);
            return Followed::SameUnit(u.clone());
        }
    }
    let Some(from) = design_range(p) else {
        record(p, vol);
        return Followed::NoRange;
    };
    let Some(m) = Remap::new(from, to) else {
        return Followed::NoRange;
    };
    let span = to.1 - to.0;
    if (from.0 - to.0).abs() <= SAME_RANGE * span && (from.1 - to.1).abs() <= SAME_RANGE * span {
        record(p, vol);
        return Followed::Fits;
    }
    apply(p, &m, vol.value_unit.clone());
    Followed::Rescaled(m)
}

/// A range for the status line: `lo…hi`, each as [`show`] writes it.
pub fn show_range((lo, hi): (f64, f64)) -> String {
    format!("{}…{}", show(lo), show(hi))
}

/// A value for the status line: four significant digits, no exponent for everyday ranges.
pub fn show(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if v.abs() >= 1e6 || v.abs() < 1e-3 {
        format!("{v:.3e}")
    } else {
        let digits = (4 - (v.abs().max(1e-300).log10().floor() as i32 + 1)).clamp(0, 6) as usize;
        format!("{v:.digits$}")
    }
}

impl Followed {
    /// What happened, for the status line (`None` where nothing worth saying did).
    pub fn describe(&self) -> Option<String> {
        match self {
            Followed::Rescaled(m) => Some(format!(
                "transfer function rescaled from {} (the preset's range) to {} (this volume's); Undo reverts it",
                show_range(m.from),
                show_range(m.to)
            )),
            Followed::SameUnit(u) => Some(format!(
                "transfer function kept in place: the preset and the volume are both in {u}"
            )),
            Followed::Fits | Followed::NoRange => None,
        }
    }
}
