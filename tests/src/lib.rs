//! Cross-crate integration tests of tag-rs live in `tests/tests/` (this library is empty: the tests use the
//! crates through their public APIs only); `tests/reference/` holds the scripts that produced reference numbers.
