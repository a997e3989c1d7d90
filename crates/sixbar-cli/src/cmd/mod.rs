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

/// Exit status of `replay`, `export` and `report` when the log is damaged, lost records or
/// does not end cleanly ([`sixbar_record::Log::is_complete`]): what it holds was processed, but
/// not the whole run (a replay of half a log is not a determinism check of the run).
pub const EXIT_INCOMPLETE_LOG: u8 = 4;

/// The log a reader processed is not the whole run (exit
/// [`EXIT_INCOMPLETE_LOG`]); `problems` as [`sixbar_record::Log::problems`] has them.
#[derive(Debug)]
pub struct IncompleteLog {
    /// The log.
    pub path: std::path::PathBuf,
    /// What is wrong with it.
    pub problems: String,
    /// What was done with the part that was read, e.g. "replayed the 989 commands before it".
    pub done: String,
}

impl std::fmt::Display for IncompleteLog {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} is not whole ({}): {}, not the whole run (exit status {EXIT_INCOMPLETE_LOG})",
            self.path.display(),
            self.problems,
            self.done
        )
    }
}

impl std::error::Error for IncompleteLog {}

impl IncompleteLog {
    /// `Err` when `log` is not whole, saying what was `done` with the rest.
    pub fn check<T>(
        path: &std::path::Path,
        log: &sixbar_record::Log<T>,
        done: impl FnOnce() -> String,
    ) -> anyhow::Result<()> {
        if log.is_complete() {
            return Ok(());
        }
        Err(Self {
            path: path.to_owned(),
            problems: log
                .problems()
                .unwrap_or_else(|| "it does not end cleanly".to_owned()),
            done: done(),
        }
        .into())
    }
}

/// Refuses an output directory (`flag DIR`) that exists as something else, e.g. a file, before
/// the work starts (creating it later would fail with a bare "File exists").
pub fn check_out_dir(flag: &str, dir: &std::path::Path) -> anyhow::Result<()> {
    if dir.exists() && !dir.is_dir() {
        anyhow::bail!("{flag} {}: exists and is not a directory", dir.display());
    }
    Ok(())
}
