//! `no_std` but allocates: using this from the no_std check must fail to build (no allocator).
#![no_std]
extern crate alloc;

/// Allocates.
pub fn leak() -> usize {
    alloc::vec![1u8, 2, 3].len()
}
