//! The one integration-test binary of volstudio; one module per topic.

// Test oracles index several arrays with one index, as the formulas they check do.
#![allow(clippy::needless_range_loop)]
// Tables of cases spell their tuples out where they are listed.
#![allow(clippy::type_complexity)]

mod support;

mod animation;
mod bad_input;
mod cli;
mod derived;
mod design;
mod dicom;
mod distributed;
mod formats;
mod fuzz;
mod gpu;
mod optics;
mod peers;
mod phantoms;
mod readers;
mod render;
mod spectrum;
mod ui;
