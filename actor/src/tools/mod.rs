//! Tools for people: look at the playroom (`snapshot`, `shapes`) and time it (`bench`).

pub mod bench;
pub mod shapes;
pub mod snapshot;
pub mod step_bench;
