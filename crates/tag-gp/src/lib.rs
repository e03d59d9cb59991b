//! tag-gp
