//! vtk.js HttpDataSetReader folders: `index.json` (a vtkImageData with extent, spacing, origin and
//! one point-data array) and the array's bytes under `data/<id>` or `data/<id>.gz`.

use super::{check_spacing, checked_count, file_len, read_samples, unit, Encoding};
use crate::volume::{Endian, Volume, VolumeError, VoxelType};
use std::path::Path;

pub fn read(dir: &Path) -> Result<Volume, VolumeError> {
    let index = dir.join("index.json");
    let text = std::fs::read_to_string(&index).map_err(|e| VolumeError::io(&index, e))?;
    let j: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| VolumeError::invalid(&index, format!("bad JSON: {e}")))?;
    if j["vtkClass"] != "vtkImageData" {
        return Err(VolumeError::field(&index, "vtkClass", "vtkImageData", &j["vtkClass"]));
    }
    let nums = |k: &str, len: usize| -> Result<Vec<f64>, VolumeError> {
        let v: Option<Vec<f64>> = j[k].as_array().map(|a| a.iter().filter_map(|x| x.as_f64()).collect());
        v.filter(|v| v.len() == len)
            .ok_or_else(|| VolumeError::field(&index, k, format!("{len} numbers"), &j[k]))
    };
    let ext = nums("extent", 6)?;
    let dims: Vec<usize> = (0..3)
        .map(|a| (ext[2 * a + 1] - ext[2 * a] + 1.0).max(0.0) as usize)
        .collect();
    let n = checked_count(&index, "extent", &dims)?;
    let arr = &j["pointData"]["arrays"][0]["data"];
    if arr.is_null() {
        return Err(VolumeError::field(&index, "pointData.arrays", "one array", "none"));
    }
    let ty = match arr["dataType"].as_str().unwrap_or("") {
        "Uint8Array" => VoxelType::U8,
        "Int8Array" => VoxelType::I8,
        "Uint16Array" => VoxelType::U16,
        "Int16Array" => VoxelType::I16,
        "Uint32Array" => VoxelType::U32,
        "Int32Array" => VoxelType::I32,
        "Float32Array" => VoxelType::F32,
        "Float64Array" => VoxelType::F64,
        o => {
            return Err(VolumeError::field(
                &index,
                "dataType",
                "a typed-array name such as Uint8Array",
                o,
            ))
        }
    };
    if arr["numberOfComponents"].as_u64().unwrap_or(1) != 1 {
        return Err(VolumeError::unsupported(
            &index,
            "a multi-component array",
            "volstudio reads scalar volumes",
        ));
    }
    if let Some(size) = arr["size"].as_u64() {
        if size as usize != n {
            return Err(VolumeError::field(
                &index,
                "size",
                format!("{n} (the extent's voxel count)"),
                size,
            ));
        }
    }
    let endian = if arr["ref"]["encode"] == "BigEndian" {
        Endian::Big
    } else {
        Endian::Little
    };
    let base = dir.join(arr["ref"]["basepath"].as_str().unwrap_or("data"));
    let id = arr["ref"]["id"]
        .as_str()
        .ok_or_else(|| VolumeError::field(&index, "ref.id", "a data file id", "nothing"))?;
    let (file, enc) = if base.join(format!("{id}.gz")).exists() {
        (base.join(format!("{id}.gz")), Encoding::Gzip)
    } else {
        (base.join(id), Encoding::Raw)
    };
    let len = file_len(&file)?;
    let data = read_samples(&file, "size", super::open(&file)?, len, ty, n, endian, enc, true)?;
    let name = dir
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut v = Volume::new(name, [dims[0], dims[1], dims[2]], 1, data);
    if !j["spacing"].is_null() {
        v.spacing = check_spacing(&index, "spacing", &nums("spacing", 3)?)?;
    }
    if !j["origin"].is_null() {
        let o = nums("origin", 3)?;
        v.origin = [o[0], o[1], o[2]];
    }
    if !j["direction"].is_null() {
        let d = nums("direction", 9)?;
        for a in 0..3 {
            if let Some(u) = unit([d[a], d[3 + a], d[6 + a]]) {
                v.axes[a] = u;
            }
        }
    }
    Ok(v)
}
