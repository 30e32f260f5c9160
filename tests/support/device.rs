//! A GPU device for the tests, or a loud skip (a failure when `CI` is set).

use volstudio::gpu::{GpuContext, GpuOptions};

/// A device with the options the environment sets, or `None` after a loud skip; panics under
/// `CI`, where lavapipe must be there.
pub fn device() -> Option<GpuContext> {
    match GpuContext::new(&GpuOptions::from_env()) {
        Ok(c) => {
            eprintln!(
                "GPU tests on {} ({:?})",
                c.adapter_info.name, c.adapter_info.device_type
            );
            Some(c)
        }
        Err(e) if std::env::var_os("CI").is_some() => panic!("CI is set but there is no GPU adapter: {e}"),
        Err(e) => {
            eprintln!("SKIPPED (no GPU adapter): {e}");
            None
        }
    }
}
