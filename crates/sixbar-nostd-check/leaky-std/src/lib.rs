//! Links std (no `#![no_std]`): using this from the no_std check must fail to build.

/// Uses std so that it is really linked.
pub fn leak() -> usize {
    std::env::args().count()
}
