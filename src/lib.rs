//! sef: the Sharing Experience Framework (Vuong et al., IJCAI-19) for multi-task RL, on Burn.
//!
//! Data flows one way: a map file becomes a grid world ([`env`]); the iteration's snapshot of
//! the networks ([`agent`], [`nets`]) gives per-cell policy tables that roll out episodes
//! ([`rollout`]); episodes become returns and advantages; advantages and share decisions
//! ([`sharing`], eqs. 3-4; [`sharing::z`], eqs. 6-10) become per-row loss targets
//! ([`losses`]); the losses update the networks ([`optim`]); [`iteration`] runs one iteration
//! of each method and [`train`] the whole run, with curves and checkpoints
//! ([`train::checkpoint`]).

pub mod agent;
pub mod backend;
pub mod config;
pub mod cpu;
pub mod curves;
pub mod env;
pub mod error;
pub mod evaluate;
pub mod experiment;
pub mod files;
pub mod iteration;
pub mod kind;
pub mod losses;
pub mod method;
pub mod nets;
pub mod optim;
pub mod plot;
pub mod provenance;
pub mod report;
pub mod rollout;
pub mod runs;
pub mod sharing;
pub mod stop;
pub mod tables;
pub mod train;

pub use backend::Backend;
pub use config::TrainConfig;
pub use error::{Error, Result};
pub use method::Method;
pub use stop::Stop;
pub use train::Run;
