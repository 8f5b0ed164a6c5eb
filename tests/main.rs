//! Playroom's integration tests, one binary (ripgrep-style): real processes, real iceoryx2, the
//! smoke profile. Tests that start `actor`/`learner` processes use the release binaries that
//! `scripts/test.sh` builds (via scripts/setup.sh) and fail with a clear message when they are missing.

mod campaign;
mod cli;
mod fixture;
mod hostile;
mod launcher;
mod network;
mod processes;
mod transport;
mod util;
mod watch;
