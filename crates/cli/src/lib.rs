//! armctl-cli's library part: the input readers the fuzz targets reach with the command's own code (the states
//! files of `armctl dynamics`). The binary `armctl` is `main.rs`.
#![warn(missing_docs)]
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

pub mod states;
