//! Placeholder: this subcommand is being written (see the open issues).

/// Arguments (none yet).
#[derive(clap::Args)]
pub struct Args {}

/// Refuses to run until implemented.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("this subcommand is not implemented yet")
}
