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

/// Refuses an output directory (`flag DIR`) that exists as something else, e.g. a file, before
/// the work starts (creating it later would fail with a bare "File exists").
pub fn check_out_dir(flag: &str, dir: &std::path::Path) -> anyhow::Result<()> {
    if dir.exists() && !dir.is_dir() {
        anyhow::bail!("{flag} {}: exists and is not a directory", dir.display());
    }
    Ok(())
}
