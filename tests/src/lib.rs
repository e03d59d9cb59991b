//! Cross-crate integration tests of tag-rs live in `tests/tests/` (this library is empty: the tests use the
//! crates through their public APIs only); `tests/reference/` holds the scripts that produced reference numbers.

/// The repository README's Rust blocks (the library quickstart), compiled and run as doctests so that the code a
/// reader copies works.
#[doc = include_str!("../../README.md")]
#[cfg(doctest)]
pub struct ReadmeQuickstart;
