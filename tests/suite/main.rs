//! semmap's integration tests: one binary, a module per area.

mod collection;
mod flatten;
mod fuzz;
mod geodesics;
mod malformed;
mod map;
mod matching;
mod ncs;
mod onto;
mod param;
mod repair;
mod shared_data;
mod upright;
