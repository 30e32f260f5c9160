//! Transfer-function design from the data: fitting a function to a volume's value range
//! ([`fit`]) and proposing one from the volume's derivatives and its contour spectrum
//! ([`suggest`]). Plain functions over a [`crate::volume::Volume`] and [`RenderParams`], shared by
//! the studio and the command line.
//!
//! [`RenderParams`]: crate::render::RenderParams

pub mod fit;
pub mod suggest;
