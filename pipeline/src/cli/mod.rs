//! The command line's pieces (modules of the `semmap` binary; the library sits beside them in
//! src/): the arguments, the single-stage subcommands, `semmap A B`, the benchmarks, and the
//! helpers they share.

mod args;
mod benches;
mod common;
mod ncs;
mod pair;
mod stages;

pub(crate) use args::*;
pub(crate) use benches::*;
pub(crate) use common::*;
pub(crate) use ncs::*;
pub(crate) use pair::*;
pub(crate) use stages::*;
