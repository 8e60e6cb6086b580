//! sef: the Sharing Experience Framework (Vuong et al., IJCAI-19) for multi-task RL, on Burn.
//!
//! Data flows one way: a map file becomes a grid world ([`env`]); the iteration's snapshot of
//! the networks ([`agent`], [`nets`]) gives per-cell policy tables that roll out episodes
//! ([`rollout`]); episodes become returns and advantages; advantages and share decisions
//! ([`sharing`], eqs. 3-4; [`zlearn`], eqs. 6-10) become per-sample loss weights ([`losses`]);
//! the losses update the networks ([`optim`]); [`methods`] runs one iteration of each method
//! and [`train`] the whole run, with curves and checkpoints ([`checkpoint`]).

pub mod agent;
pub mod backend;
pub mod bench;
pub mod checkpoint;
pub mod config;
pub mod env;
pub mod error;
pub mod evaluate;
pub mod experiment;
pub mod host;
pub mod io;
pub mod losses;
pub mod mapinfo;
pub mod methods;
pub mod nets;
pub mod optim;
pub mod plot;
pub mod report;
pub mod rollout;
pub mod sharing;
pub mod train;
pub mod zlearn;

pub use backend::Backend;
pub use config::TrainConfig;
pub use error::{Error, Result};
pub use methods::Method;
pub use train::Run;
