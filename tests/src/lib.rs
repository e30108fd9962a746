//! Workspace-level checks. The README's Rust examples are compiled and run as doc tests here,
//! so the README cannot drift from the API.

#[doc = include_str!("../../README.md")]
#[allow(dead_code)]
mod readme {}
