//! sef's integration tests: one crate, a module per concern (one binary builds faster).

mod sef_tests {
    pub mod cli;
    pub mod commands;
    pub mod common;
    pub mod env;
    pub mod equivalence;
    pub mod experiments;
    pub mod folders;
    pub mod fuzz;
    pub mod layout;
    pub mod learning;
    pub mod math;
    pub mod models;
    pub mod provenance;
    pub mod reliability;
}
