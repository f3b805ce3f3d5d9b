//! The bench's devices as the daemon uses them: which is real and which simulated, opening them
//! through the real driver stack, and the control thread's lock-free view of them.
//!
//! Every device is chosen on its own (`[devices]` in the rig config, or the command line): the drive
//! is `sim` (simulated, SLCAN on a pseudo-terminal), `sim-virtual` (simulated, in-process virtual CAN
//! bus) or a CAN spec; the board is `sim` or a serial port. Simulated devices are reached through the
//! same code as real ones: the daemon opens `slcan:/dev/pts/N` and `/dev/pts/M` like any adapter.
//! The settings are the config's enums ([`DriveSetting`], [`BoardSetting`], [`SimMode`]), parsed once
//! by their `FromStr` for the rig file and the command line alike.

pub mod drive_units;
mod error;
pub mod rt_links;
pub mod sim;

use std::sync::Arc;
use std::time::Duration;

use leg_drivers::can::{self, CanSpec};
use leg_drivers::canopen::NodeId;
use leg_drivers::canopen::master::Master;
use leg_drivers::cia402::drive::{Drive, DriveConfig};
use leg_drivers::sensor_board::link::SensorBoardLink;
use leg_estimator::RigConfig;
pub use leg_estimator::config::{BoardSetting, DriveSetting};

pub use error::DeviceError;
use rt_links::DriveCells;
pub use sim::{BoardLine, SimBench, SimMode, SimOptions};

/// The drive: the rig's [`DriveSetting`] with a real drive's CAN spec parsed ([`CanSpec`]).
#[derive(Debug, Clone, PartialEq)]
pub enum DriveChoice {
    /// The simulated drive behind SLCAN on a pseudo-terminal.
    Sim,
    /// The simulated drive on the in-process virtual bus.
    SimVirtual,
    /// A real drive on this CAN link.
    Real(CanSpec),
}

/// Which devices to use and how.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceOptions {
    /// The drive.
    pub drive: DriveChoice,
    /// Node id of the drive.
    pub node: NodeId,
    /// The board: simulated or a real one on a serial port.
    pub board: BoardSetting,
    /// Baud rate of a real board.
    pub board_baud: u32,
    /// Timing of the simulated plant.
    pub sim_mode: SimMode,
    /// Seed of the simulated bench's noise.
    pub seed: u64,
    /// Simulated sensor noise on.
    pub noise: bool,
    /// The simulated drive's velocity unit when it is not the rig's (tests of the drive-profile
    /// checks).
    pub sim_drive_velocity_unit: Option<leg_estimator::config::VelocityUnit>,
    /// Whether the simulated drive has 0x60A9.
    pub sim_drive_si_unit: bool,
}

impl DeviceOptions {
    /// The choices of the rig config's `[devices]` section.
    pub fn from_rig(rig: &RigConfig) -> Result<Self, DeviceError> {
        let d = &rig.devices;
        let drive = match &d.drive {
            DriveSetting::Sim => DriveChoice::Sim,
            DriveSetting::SimVirtual => DriveChoice::SimVirtual,
            DriveSetting::Can(spec) => DriveChoice::Real(
                spec.parse()
                    .map_err(|e| DeviceError::Config(format!("devices.drive = {spec:?}: {e}")))?,
            ),
        };
        Ok(Self {
            drive,
            node: NodeId::new(d.drive_node)
                .map_err(|e| DeviceError::Config(format!("devices.drive_node: {e}")))?,
            board: d.board.clone(),
            board_baud: d.board_baud,
            sim_mode: d.sim_mode,
            seed: 1,
            noise: true,
            sim_drive_velocity_unit: None,
            sim_drive_si_unit: true,
        })
    }

    /// Everything simulated (the embedded default).
    pub fn all_sim(mode: SimMode) -> Self {
        Self {
            drive: DriveChoice::Sim,
            node: NodeId::new(1).unwrap_or_else(|_| unreachable!("1 is a valid node id")),
            board: BoardSetting::Sim,
            board_baud: leg_drivers::sensor_board::link::DEFAULT_BAUD,
            sim_mode: mode,
            seed: 1,
            noise: true,
            sim_drive_velocity_unit: None,
            sim_drive_si_unit: true,
        }
    }

    /// Whether any device is simulated.
    pub fn any_sim(&self) -> bool {
        !matches!(self.drive, DriveChoice::Real(_)) || self.board == BoardSetting::Sim
    }

    /// Whether both devices are simulated (the cross-device encoder check compares like with like).
    pub fn all_simulated(&self) -> bool {
        !matches!(self.drive, DriveChoice::Real(_)) && self.board == BoardSetting::Sim
    }

    /// Whether the cycle runs in lock-step with a simulated plant.
    pub fn lockstep(&self) -> bool {
        !matches!(self.drive, DriveChoice::Real(_)) && self.sim_mode == SimMode::LockStep
    }

    /// One line describing the choices.
    pub fn describe(&self) -> String {
        let drive = match &self.drive {
            DriveChoice::Sim => "simulated (SLCAN on a pty)".to_string(),
            DriveChoice::SimVirtual => "simulated (virtual CAN bus)".to_string(),
            DriveChoice::Real(s) => format!("real on {s}"),
        };
        let board = match &self.board {
            BoardSetting::Sim => "simulated (pty)".to_string(),
            BoardSetting::Serial(p) => format!("real on {}", p.display()),
        };
        let mode = match (&self.drive, &self.board) {
            (DriveChoice::Real(_), BoardSetting::Sim) => {
                ", board plant on the wall clock".to_string()
            }
            (DriveChoice::Real(_), BoardSetting::Serial(_)) => String::new(),
            _ => format!(", plant {}", self.sim_mode.name()),
        };
        format!("drive {drive}, sensor board {board}{mode}")
    }
}

/// The opened devices.
pub struct Devices {
    /// The CiA 402 drive (started up, not yet enabled).
    pub drive: Drive,
    /// The CANopen master of the drive's link.
    pub master: Master,
    /// The sensor-board link.
    pub board: SensorBoardLink,
    /// The simulated parts, if any.
    pub sim: Option<SimBench>,
    /// Where each device was found.
    pub drive_link: String,
    /// Where the board was found.
    pub board_link: String,
    /// What the drive's start-up found and configured.
    pub startup: leg_drivers::cia402::drive::StartupReport,
}

/// The watchdogs a session on these devices runs with: the rig's, or in lock-step mode
/// [`leg_estimator::config::WatchdogConfig::for_lockstep`] (a host stall cannot move a plant that
/// waits for the SYNC, so it must not end the experiment either).
pub fn effective_watchdogs(
    rig: &RigConfig,
    opts: &DeviceOptions,
) -> leg_estimator::config::WatchdogConfig {
    if opts.lockstep() {
        rig.watchdogs.for_lockstep()
    } else {
        rig.watchdogs.clone()
    }
}

/// Start simulated devices, open the links and bring the drive up (start-up only; enabling
/// operation is the caller's, after the last checks). Must run within a tokio runtime.
pub async fn open(
    rig: &RigConfig,
    opts: &DeviceOptions,
    cells: Arc<DriveCells>,
) -> Result<Devices, DeviceError> {
    let sim = if opts.any_sim() {
        Some(SimBench::start(
            rig,
            &SimOptions {
                drive: match opts.drive {
                    DriveChoice::Sim => Some(false),
                    DriveChoice::SimVirtual => Some(true),
                    DriveChoice::Real(_) => None,
                },
                board: opts.board == BoardSetting::Sim,
                node: opts.node,
                mode: opts.sim_mode,
                seed: opts.seed,
                noise: opts.noise,
                velocity_unit: opts.sim_drive_velocity_unit,
                si_unit: opts.sim_drive_si_unit,
            },
            cells,
        )?)
    } else {
        None
    };
    let spec: CanSpec = match (&opts.drive, sim.as_ref().and_then(|s| s.drive.as_ref())) {
        (DriveChoice::Real(s), _) => s.clone(),
        (_, Some(d)) => d
            .spec
            .parse()
            .map_err(|e| DeviceError::Sim(format!("simulated drive spec: {e}")))?,
        _ => return Err(DeviceError::Sim("simulated drive missing".into())),
    };
    let transport = can::open(&spec).await.map_err(|cause| DeviceError::Can {
        spec: spec.to_string(),
        cause,
    })?;
    let master = Master::try_new(transport, Duration::from_millis(500)).map_err(|cause| {
        DeviceError::Can {
            spec: spec.to_string(),
            cause,
        }
    })?;
    let w = &effective_watchdogs(rig, opts);
    let mut cfg = DriveConfig::new(opts.node);
    cfg.gear_ratio = rig.motor.gear_ratio;
    cfg.max_knee_torque_nm = rig.limits.knee_torque_nm;
    cfg.heartbeat_period_ms = w.heartbeat_period_ms;
    cfg.heartbeat_timeout = Duration::from_millis(u64::from(w.heartbeat_timeout_ms));
    cfg.rpdo_timeout_ms = w.drive_rpdo_timeout_ms;
    let mut drive = Drive::new(master.clone(), cfg);
    let startup = drive.start_up().await?;
    let (board, board_link) = match (&opts.board, sim.as_ref().and_then(|s| s.board.as_ref())) {
        (BoardSetting::Serial(p), _) => (
            SensorBoardLink::open(p, opts.board_baud)?,
            format!("{} @ {} baud", p.display(), opts.board_baud),
        ),
        (_, Some(b)) => (
            SensorBoardLink::open(&b.path, opts.board_baud)?,
            format!("{} (simulated)", b.path.display()),
        ),
        _ => return Err(DeviceError::Sim("simulated board missing".into())),
    };
    Ok(Devices {
        drive,
        master,
        board,
        sim,
        drive_link: spec.to_string(),
        board_link,
        startup,
    })
}
