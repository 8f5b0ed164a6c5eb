//! Tools for people: look at the playroom (`snapshot`, `shapes`), at what a trained agent expects
//! (`selfpred`), and time it (`bench`).

pub mod bench;
pub mod shapes;
pub mod selfpred;
pub mod snapshot;
pub mod step_bench;
