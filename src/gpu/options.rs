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
                lut_storage: true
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
    }
}
