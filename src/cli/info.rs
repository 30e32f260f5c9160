//! `volstudio info VOLUME [--json]`.

use super::VolumeArgs;
use crate::volume::Volume;
use clap::Args;

#[derive(Debug, Args)]
pub struct InfoArgs {
    #[command(flatten)]
    pub volume: VolumeArgs,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: &InfoArgs) -> anyhow::Result<()> {
    if a.volume.series.as_deref() == Some("") {
        return list_series(a);
    }
    let v = a.volume.load(None)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&info_json(&v))?);
    } else {
        print!("{}", info_text(&v));
    }
    Ok(())
}

/// `info FOLDER --series`: the DICOM series (stacks) of a folder, largest first.
fn list_series(a: &InfoArgs) -> anyhow::Result<()> {
    let spec = a
        .volume
        .volume
        .as_deref()
        .ok_or_else(|| anyhow::anyhow!("--series lists the DICOM series of a VOLUME folder: give the folder"))?;
    let series = crate::volume::dicom_series(spec)?;
    if a.json {
        let list: Vec<serde_json::Value> = series
            .iter()
            .map(|s| {
                serde_json::json!({
                    "uid": s.uid, "number": s.number, "description": s.description,
                    "modality": s.modality, "rows": s.rows, "columns": s.cols,
                    "files": s.files, "images": s.images, "first": s.first,
                })
            })
            .collect();
        println!("{}", serde_json::to_string_pretty(&list)?);
    } else {
        for s in &series {
            println!("{s}");
        }
    }
    Ok(())
}

/// The anatomical orientation code of the index axes (`RAS`, `LPS`, ...).
pub fn orientation_code(v: &Volume) -> String {
    v.axes
        .iter()
        .map(|d| {
            let (w, c) = (0..3)
                .map(|w| (w, d[w]))
                .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
                .unwrap_or((0, 1.0));
            match (w, c >= 0.0) {
                (0, true) => 'R',
                (0, false) => 'L',
                (1, true) => 'A',
                (1, false) => 'P',
                (_, true) => 'S',
                (_, false) => 'I',
            }
        })
        .collect()
}

pub fn info_json(v: &Volume) -> serde_json::Value {
    serde_json::json!({
        "name": v.name,
        "dims": v.dims,
        "timesteps": v.timesteps,
        "spacing": v.spacing,
        "spacing_unit": v.spacing_unit,
        "origin": v.origin,
        "axes": v.axes,
        "orientation": orientation_code(v),
        "voxel_type": v.voxel_type().name(),
        "value_scale": v.value_scale,
        "value_offset": v.value_offset,
        "value_unit": v.value_unit,
        "min": v.stats.min,
        "max": v.stats.max,
        "nan_count": v.stats.nan_count,
        "inf_count": v.stats.inf_count,
        "memory_bytes": v.data.byte_len(),
        "mapped": v.data.is_mapped(),
        "time_step_s": v.time_step_s,
        "notes": v.notes,
    })
}

/// A number with at most 6 significant digits (spacings read as f32 print as 2.5, not 2.4999999).
fn num(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{}", x + 0.0);
    }
    let digits = (6 - 1 - x.abs().log10().floor() as i32).clamp(0, 12) as usize;
    let s = format!("{x:.digits$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

fn human_bytes(b: usize) -> String {
    let b = b as f64;
    if b >= 1024.0 * 1024.0 * 1024.0 {
        format!("{:.2} GiB", b / (1024.0 * 1024.0 * 1024.0))
    } else if b >= 1024.0 * 1024.0 {
        format!("{:.1} MiB", b / (1024.0 * 1024.0))
    } else {
        format!("{:.1} KiB", b / 1024.0)
    }
}

pub fn info_text(v: &Volume) -> String {
    let unit = v.spacing_unit.as_deref().map(|u| format!(" {u}")).unwrap_or_default();
    let vunit = v.value_unit.as_deref().map(|u| format!(" {u}")).unwrap_or_default();
    let mut s = String::new();
    let mut row = |k: &str, val: String| s.push_str(&format!("{k:<12}{val}\n"));
    row("volume", v.name.clone());
    row("dims", format!("{} × {} × {}", v.dims[0], v.dims[1], v.dims[2]));
    row(
        "timesteps",
        match v.time_step_s {
            Some(dt) if v.timesteps > 1 => format!("{} (every {} s)", v.timesteps, num(dt)),
            _ => v.timesteps.to_string(),
        },
    );
    row(
        "spacing",
        format!(
            "{} × {} × {}{unit}",
            num(v.spacing[0]),
            num(v.spacing[1]),
            num(v.spacing[2])
        ),
    );
    row(
        "orientation",
        format!(
            "{} (origin {}, {}, {})",
            orientation_code(v),
            num(v.origin[0]),
            num(v.origin[1]),
            num(v.origin[2])
        ),
    );
    let rescale = if v.value_scale != 1.0 || v.value_offset != 0.0 {
        format!(" (raw × {} + {})", v.value_scale, v.value_offset)
    } else {
        String::new()
    };
    row("voxel type", format!("{}{rescale}", v.voxel_type().name()));
    row("range", format!("{} … {}{vunit}", num(v.stats.min), num(v.stats.max)));
    row("NaN / Inf", format!("{} / {}", v.stats.nan_count, v.stats.inf_count));
    row(
        "memory",
        if v.data.is_mapped() {
            format!(
                "{} mapped from the file (read as needed, not held)",
                human_bytes(v.data.byte_len())
            )
        } else {
            human_bytes(v.data.byte_len())
        },
    );
    for n in &v.notes {
        row("note", n.clone());
    }
    s
}
