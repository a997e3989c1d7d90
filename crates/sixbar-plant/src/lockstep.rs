//! In-process lockstep: the plant behind the HAL, and the one loop shared by `sixbar simulate`
//! and the two-process demo (so that both produce the same bits).

use sixbar_hal::{ActuatorBank, BankCommand, BankReadings, ErrorType};

use crate::{CommandRejected, Plant};

/// The plant as an [`ActuatorBank`]: `read` samples [`Plant::readings`], `command` is
/// [`Plant::apply_command`]. Time advances only through [`Plant::advance`].
pub struct PlantBank<'a> {
    plant: &'a mut Plant,
}

impl<'a> PlantBank<'a> {
    /// Wraps a plant.
    pub fn new(plant: &'a mut Plant) -> Self {
        Self { plant }
    }
    /// The wrapped plant.
    pub fn plant(&mut self) -> &mut Plant {
        self.plant
    }
}

impl ErrorType for PlantBank<'_> {
    type Error = CommandRejected;
}

impl ActuatorBank for PlantBank<'_> {
    fn read(&mut self) -> Result<BankReadings, CommandRejected> {
        Ok(self.plant.readings())
    }
    fn command(&mut self, command: &BankCommand) -> Result<(), CommandRejected> {
        self.plant.apply_command(command)
    }
}

/// What a lockstep run did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct LockstepSummary {
    /// Control periods run.
    pub periods: u64,
    /// Commands the plant refused (the previous setpoints were kept).
    pub commands_rejected: u64,
    /// The controller ended the run before `periods`.
    pub stopped_early: bool,
}

/// Runs `periods` control periods in the pinned lockstep order:
/// `r = plant.readings(); cmd = controller(t, &r); plant.apply_command(&cmd); plant.advance(period)`.
///
/// `controller` gets the plant time (us) and the readings and returns the command, `None` to
/// stop, or an error that aborts the run (e.g. a transport failure in the demo). `observe` sees
/// the plant once before the first period (the gait start) and after every period.
pub fn run_lockstep<E>(
    plant: &mut Plant,
    periods: u64,
    mut controller: impl FnMut(u64, &BankReadings) -> Result<Option<BankCommand>, E>,
    mut observe: impl FnMut(&Plant),
) -> Result<LockstepSummary, E> {
    let period = plant.config().control_period_us;
    let mut summary = LockstepSummary::default();
    observe(plant);
    for _ in 0..periods {
        let t = plant.time_us();
        let r = plant.readings();
        let Some(cmd) = controller(t, &r)? else {
            summary.stopped_early = true;
            break;
        };
        if plant.apply_command(&cmd).is_err() {
            summary.commands_rejected += 1;
        }
        plant.advance(period);
        summary.periods += 1;
        observe(plant);
    }
    Ok(summary)
}
