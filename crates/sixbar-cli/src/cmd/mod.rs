//! One module per subcommand; each has `Args` (clap) and `run(Args) -> anyhow::Result<()>`.

pub mod bench;
pub mod ctl;
pub mod demo;
pub mod ensemble;
pub mod export;
pub mod gait;
pub mod model;
pub mod plant;
pub mod replay;
pub mod report;
pub mod simulate;
