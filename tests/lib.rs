//! Playroom's integration tests live in the `integration` test binary (`main.rs`); this library is
//! empty and exists only because a package needs a library or binary target besides its tests.
