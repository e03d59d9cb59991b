//! Cross-crate integration tests of tag-rs live in `tests/tests/`; this library is empty on purpose.
