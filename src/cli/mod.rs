//! The subcommands of the binary other than `run` and `info` (which stay in `main.rs`), one
//! file each.

pub mod bench;
pub mod check;
