//! `volstudio synth NAME --dims X,Y,Z[,T] --type TYPE --out FILE.nrrd`: a phantom of any size,
//! written to disk a few slices at a time.

use crate::volume::synth;
use clap::Args;

#[derive(Debug, Args)]
pub struct SynthArgs {
    /// The phantom: sphere, radial2, marschner-lobb, marschner-lobb-u8, shepp-logan, ct-head,
    /// ct-anatomy, torus, tissue-bone or constant.
    pub name: String,
    /// Voxels along x, y and z, and timesteps (the phantom grows from half to full size over them).
    #[arg(long, value_name = "X,Y,Z[,T]", value_delimiter = ',', required = true)]
    pub dims: Vec<usize>,
    /// The sample type: u8, u16, i16 or f32.
    #[arg(long = "type", value_name = "TYPE", default_value = "u16")]
    pub ty: String,
    /// The NRRD file to write (raw, little-endian; written whole or not at all).
    #[arg(long, value_name = "FILE.nrrd")]
    pub out: std::path::PathBuf,
}

pub fn run(a: &SynthArgs) -> anyhow::Result<()> {
    let shape = match a.dims[..] {
        [x, y, z] => synth::FileShape {
            dims: [x, y, z],
            timesteps: 1,
        },
        [x, y, z, t] => synth::FileShape {
            dims: [x, y, z],
            timesteps: t,
        },
        _ => anyhow::bail!("--dims takes X,Y,Z or X,Y,Z,T; got {} numbers", a.dims.len()),
    };
    let start = std::time::Instant::now();
    let mut last = 0;
    let bytes = synth::write_nrrd(&a.name, shape, &a.ty, &a.out, &mut |done, total| {
        let pct = 100 * done / total.max(1);
        if pct >= last + 10 || done == total {
            eprint!("\r{pct:3} %");
            last = pct;
        }
    })?;
    eprintln!(
        "\rwrote {}: {} × {} × {}{} {} samples, {:.1} MB in {:.1} s",
        a.out.display(),
        shape.dims[0],
        shape.dims[1],
        shape.dims[2],
        if shape.timesteps > 1 {
            format!(" × {} timesteps", shape.timesteps)
        } else {
            String::new()
        },
        a.ty,
        bytes as f64 / 1e6,
        start.elapsed().as_secs_f64()
    );
    Ok(())
}
