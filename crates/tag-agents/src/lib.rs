//! `tag-agents`: a skeleton. See `docs/design.md` for what this crate will own; it is filled by a later issue.
