//! Commands only the `sef` binary needs: timing, map inspection, drawing policies.

pub mod bench;
pub mod map_inspect;
pub mod show_policy;
