//! What the GPU layer may be told from outside, for diagnosis: which adapter, how the ray marcher
//! reads and uploads values, where the classification table goes. The studio and the CLI build
//! one [`GpuOptions`] at start (from the environment: [`GpuOptions::from_env`]) and hand it to
//! [`super::GpuContext::new`], which keeps it; nothing below them reads the environment.

/// Which adapter to use (`VOLSTUDIO_ADAPTER`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum AdapterChoice {
    /// A hardware adapter where there is one, else a software one (lavapipe).
    #[default]
    Any,
    /// Only a hardware adapter (`hardware`).
    Hardware,
    /// Only a software adapter (`software`).
    Software,
}

/// How the ray marcher reconstructs values (`VOLSTUDIO_FILTER`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum FilterChoice {
    /// The device's texture filter where a probe finds it exact, the packed values buffer for
    /// 8-bit samples on a CPU device.
    #[default]
    Auto,
    /// The shader's own trilinear filter, never the texture units' (`manual`); no packed buffer.
    Manual,
    /// The values texture, never the packed buffer (`texture`).
    Texture,
    /// The packed values buffer for every volume (`packed`).
    Packed,
}

/// Options for the GPU layer.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct GpuOptions {
    pub adapter: AdapterChoice,
    pub filter: FilterChoice,
    /// Upload every volume as 32-bit floats, whatever its samples' width (`VOLSTUDIO_UPLOAD=f32`).
    pub upload_f32: bool,
    /// Keep the classification table in a storage buffer where a CPU device would put it in a
    /// uniform buffer (`VOLSTUDIO_LUT=storage`).
    pub lut_storage: bool,
    /// `VOLSTUDIO_MAX_TEXTURE_3D`: a 3D-texture limit below the device's (at least 16), so that
    /// the brick pool's paths can be exercised on any device.
    pub max_texture_3d: Option<u32>,
    /// `VOLSTUDIO_GPU_BUDGET_MIB`: the GPU memory the volume textures may take, in MiB
    /// (default [`super::bricked::DEFAULT_BUDGET_MIB`] on a CPU device,
    /// [`super::bricked::DEFAULT_GPU_BUDGET_MIB`] on a GPU); a volume over it is bricked.
    pub budget_mib: Option<u64>,
}

impl GpuOptions {
    /// The options the environment variables `VOLSTUDIO_ADAPTER`, `VOLSTUDIO_FILTER`,
    /// `VOLSTUDIO_UPLOAD` and `VOLSTUDIO_LUT` set; an unset or unknown value keeps the default.
    pub fn from_env() -> GpuOptions {
        GpuOptions::from_vars(|name| std::env::var(name).ok())
    }

    /// As [`GpuOptions::from_env`], with the variables looked up by `var`.
    pub fn from_vars(var: impl Fn(&str) -> Option<String>) -> GpuOptions {
        let lower = |name: &str| var(name).unwrap_or_default().to_ascii_lowercase();
        GpuOptions {
            adapter: match lower("VOLSTUDIO_ADAPTER").as_str() {
                "hardware" => AdapterChoice::Hardware,
                "software" => AdapterChoice::Software,
                _ => AdapterChoice::Any,
            },
            filter: match lower("VOLSTUDIO_FILTER").as_str() {
                "manual" => FilterChoice::Manual,
                "texture" => FilterChoice::Texture,
                "packed" => FilterChoice::Packed,
                _ => FilterChoice::Auto,
            },
            upload_f32: lower("VOLSTUDIO_UPLOAD") == "f32",
            lut_storage: var("VOLSTUDIO_LUT").is_some_and(|v| v == "storage"),
            max_texture_3d: positive(&var, "VOLSTUDIO_MAX_TEXTURE_3D").map(|n| n.clamp(16, u32::MAX as u64) as u32),
            budget_mib: positive(&var, "VOLSTUDIO_GPU_BUDGET_MIB"),
        }
    }
}

/// A positive whole number from variable `name`; a value that is not one is left out with a
/// warning naming the variable, so a typo is seen rather than silently meaning the default.
pub(crate) fn positive(var: &impl Fn(&str) -> Option<String>, name: &str) -> Option<u64> {
    let v = var(name)?;
    match v.trim().parse::<u64>() {
        Ok(n) if n > 0 => Some(n),
        _ => {
            eprintln!("volstudio: {name}={v:?} is not a positive whole number; left out");
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_variable_sets_its_option_and_unknown_values_keep_the_default() {
        let vars = |pairs: &'static [(&'static str, &'static str)]| {
            GpuOptions::from_vars(move |n| pairs.iter().find(|(k, _)| *k == n).map(|(_, v)| v.to_string()))
        };
        assert_eq!(vars(&[]), GpuOptions::default());
        let all = vars(&[
            ("VOLSTUDIO_ADAPTER", "Software"),
            ("VOLSTUDIO_FILTER", "PACKED"),
            ("VOLSTUDIO_UPLOAD", "F32"),
            ("VOLSTUDIO_LUT", "storage"),
        ]);
        assert_eq!(
            all,
            GpuOptions {
                adapter: AdapterChoice::Software,
                filter: FilterChoice::Packed,
                upload_f32: true,
                lut_storage: true,
                max_texture_3d: None,
                budget_mib: None,
            }
        );
        assert_eq!(
            vars(&[("VOLSTUDIO_ADAPTER", "hardware")]).adapter,
            AdapterChoice::Hardware
        );
        assert_eq!(vars(&[("VOLSTUDIO_FILTER", "manual")]).filter, FilterChoice::Manual);
        assert_eq!(vars(&[("VOLSTUDIO_FILTER", "texture")]).filter, FilterChoice::Texture);
        // As before: an unknown value is the default, and the LUT switch is case-sensitive.
        assert_eq!(vars(&[("VOLSTUDIO_FILTER", "fast")]).filter, FilterChoice::Auto);
        assert_eq!(vars(&[("VOLSTUDIO_ADAPTER", "gpu")]).adapter, AdapterChoice::Any);
        assert!(!vars(&[("VOLSTUDIO_LUT", "Storage")]).lut_storage);
        assert!(!vars(&[("VOLSTUDIO_UPLOAD", "f16")]).upload_f32);
        assert_eq!(vars(&[("VOLSTUDIO_MAX_TEXTURE_3D", "128")]).max_texture_3d, Some(128));
        assert_eq!(vars(&[("VOLSTUDIO_MAX_TEXTURE_3D", "4")]).max_texture_3d, Some(16));
        assert_eq!(vars(&[("VOLSTUDIO_GPU_BUDGET_MIB", " 64 ")]).budget_mib, Some(64));
        assert_eq!(vars(&[("VOLSTUDIO_GPU_BUDGET_MIB", "1G")]).budget_mib, None);
        assert_eq!(vars(&[("VOLSTUDIO_GPU_BUDGET_MIB", "0")]).budget_mib, None);
    }
}
