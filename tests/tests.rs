//! The one integration-test binary of volstudio; one module per topic.

mod common;

mod bad_input;
mod cli;
mod derived;
mod formats;
mod gpu;
mod optics;
mod phantoms;
mod readers;
mod render;
mod spectrum;
mod ui;
