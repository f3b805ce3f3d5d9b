//! The simulated bench behind mocked devices: a CiA 402 drive node (the [`MockDrive`]) on SLCAN over a
//! pseudo-terminal or on the in-process virtual CAN bus, and the sensor board ([`MockSensorBoard`]) on
//! another pseudo-terminal. The daemon reaches both through exactly the driver code it uses for the
//! real bench (tokio-serial, the SLCAN transport, the CANopen master, the board decoder).
//!
//! Both devices read one plant ([`Bench`]). In **lock-step** mode the drive steps the plant once per
//! SYNC, with the torque of the last RPDO, and the board sends that step's sample; nothing depends on
//! timing, so a lock-step session is reproducible. In **real-time** mode a task steps the plant on the
//! wall clock (catching up after a stall, as a real leg keeps moving while the host is frozen) and the
//! SYNC only triggers the TPDOs.
//!
//! Faults can be injected for tests: close the board's line, replace its frames by garbage, stop the
//! drive's heartbeat, make the drive send an EMCY.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU8, Ordering};
use std::time::Duration;

use leg_drivers::can::CanTransport;
use leg_drivers::can::fd_stream::FdStream;
use leg_drivers::can::slcan::SlcanTransport;
use leg_drivers::can::virtual_bus::VirtualBus;
use leg_drivers::canopen::NodeId;
use leg_drivers::cia402::State;
use leg_drivers::pty::open_raw_pty;
use leg_estimator::RigConfig;
use leg_estimator::bench::{Bench, BenchSample};
pub use leg_estimator::config::SimMode;
use leg_mock_devices::drive::{
    MockDrive, MockDriveConfig, MockDriveHandle, MockPlant, spawn_mock_drive,
};
use leg_mock_devices::sensor_board::{BoardClock, MockSensorBoard};
use tokio::sync::mpsc;
use tokio::task::JoinHandle;

use super::error::DeviceError;
use super::rt_links::DriveCells;

/// What the simulated board's line does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum BoardLine {
    /// Frames as the firmware sends them.
    Normal = 0,
    /// Every frame replaced by random bytes (line noise, wrong baud rate).
    Garbage = 1,
    /// The line is closed (cable pulled).
    Closed = 2,
}

/// Fault injection into the simulated board.
#[derive(Debug, Default)]
pub struct BoardControl(AtomicU8);

impl BoardControl {
    /// Set the line's behaviour.
    pub fn set(&self, line: BoardLine) {
        self.0.store(line as u8, Ordering::SeqCst);
    }

    fn get(&self) -> BoardLine {
        match self.0.load(Ordering::SeqCst) {
            1 => BoardLine::Garbage,
            2 => BoardLine::Closed,
            _ => BoardLine::Normal,
        }
    }
}

/// The simulated drive, where the daemon finds it.
pub struct SimDrive {
    /// CAN spec the daemon opens (`slcan:/dev/pts/N` or `virtual:NAME`).
    pub spec: String,
    /// The running mock node.
    pub handle: MockDriveHandle,
    _pty_device: Option<std::os::fd::OwnedFd>,
}

/// The simulated sensor board, where the daemon finds it.
pub struct SimBoard {
    /// Serial port path the daemon opens.
    pub path: PathBuf,
    /// Fault injection.
    pub control: Arc<BoardControl>,
    task: JoinHandle<()>,
}

/// A running simulated bench (either device or both).
pub struct SimBench {
    /// The simulated devices' own runtime (threads `leg-sim`), so the simulation's CPU is not
    /// counted as the daemon's and it cannot delay the daemon's I/O.
    runtime: Option<tokio::runtime::Runtime>,
    /// The simulated drive, if the drive is simulated.
    pub drive: Option<SimDrive>,
    /// The simulated board, if the board is simulated.
    pub board: Option<SimBoard>,
    plant_task: Option<JoinHandle<()>>,
}

impl Drop for SimBench {
    fn drop(&mut self) {
        if let Some(t) = self.plant_task.take() {
            t.abort();
        }
        if let Some(b) = &self.board {
            b.task.abort();
        }
        if let Some(rt) = self.runtime.take() {
            // Allowed from async contexts too (a plain drop is not).
            rt.shutdown_background();
        }
    }
}

/// Which devices to simulate.
#[derive(Debug, Clone)]
pub struct SimOptions {
    /// Simulate the drive (`Some(true)`: on the virtual bus; `Some(false)`: SLCAN on a pty).
    pub drive: Option<bool>,
    /// Simulate the board.
    pub board: bool,
    /// Node id of the simulated drive.
    pub node: NodeId,
    /// Plant timing.
    pub mode: SimMode,
    /// Seed of the bench's noise.
    pub seed: u64,
    /// Sensor noise on.
    pub noise: bool,
    /// The drive's velocity unit when not the rig's.
    pub velocity_unit: Option<leg_estimator::config::VelocityUnit>,
    /// Whether the drive has 0x60A9.
    pub si_unit: bool,
}

async fn board_writer(
    mut board: MockSensorBoard,
    mut rx: mpsc::UnboundedReceiver<BenchSample>,
    control: Arc<BoardControl>,
    seed: u64,
) {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0xB0A2D);
    let mut junk = [0u8; 49];
    while let Some(s) = rx.recv().await {
        let r = match control.get() {
            BoardLine::Normal => board.send(&s).await.map(|_| ()),
            BoardLine::Garbage => {
                rng.fill(&mut junk[..]);
                // Never a frame delimiter, so the decoder can only discard it.
                for b in &mut junk {
                    if *b == 0 {
                        *b = 0x55;
                    }
                }
                board.send_garbage(&junk).await
            }
            BoardLine::Closed => {
                board.close();
                return;
            }
        };
        if let Err(e) = r {
            tracing::warn!("simulated sensor board stopped: {e}");
            return;
        }
    }
}

/// Plant stepping on the wall clock (real-time mode) for a simulated drive.
fn spawn_realtime_drive_plant(plant: MockPlant, dt: f64) -> JoinHandle<()> {
    tokio::spawn(async move {
        let start = tokio::time::Instant::now();
        let mut steps = 0u64;
        loop {
            let due = (start.elapsed().as_secs_f64() / dt).floor() as u64;
            while steps < due {
                match plant.step().await {
                    Ok(Some(_)) => steps += 1,
                    Ok(None) | Err(_) => return,
                }
            }
            let next = start + Duration::from_secs_f64((steps + 1) as f64 * dt);
            tokio::time::sleep_until(next).await;
        }
    })
}

/// Plant stepping on the wall clock for a simulated board without a simulated drive: the torque is
/// the one the daemon commands to the real drive.
fn spawn_realtime_board_plant(
    mut bench: Bench,
    tap: mpsc::UnboundedSender<BenchSample>,
    cells: Arc<DriveCells>,
) -> JoinHandle<()> {
    tokio::spawn(async move {
        let dt = bench.dt();
        let start = tokio::time::Instant::now();
        let mut steps = 0u64;
        loop {
            let due = (start.elapsed().as_secs_f64() / dt).floor() as u64;
            while steps < due {
                let tau = cells.commanded_nm();
                let tau = if tau.is_finite() { tau } else { 0.0 };
                match bench.step(tau) {
                    Ok(s) => {
                        if tap.send(s).is_err() {
                            return;
                        }
                    }
                    Err(e) => {
                        tracing::error!("simulated plant failed: {e}");
                        return;
                    }
                }
                steps += 1;
            }
            let next = start + Duration::from_secs_f64((steps + 1) as f64 * dt);
            tokio::time::sleep_until(next).await;
        }
    })
}

impl SimBench {
    /// Start the simulated devices of `opts` (within a tokio runtime). `cells` receives the commanded
    /// torque when only the board is simulated.
    pub fn start(
        rig: &RigConfig,
        opts: &SimOptions,
        cells: Arc<DriveCells>,
    ) -> Result<Self, DeviceError> {
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("leg-sim")
            // The simulated devices stand for hardware with its own CPUs: they must not starve
            // behind ordinary processes (SCHED_FIFO below the daemon's threads, when permitted).
            .on_thread_start(|| {
                let _ = crate::rt::sched::try_fifo(40);
            })
            .enable_all()
            .build()
            .map_err(|e| DeviceError::Sim(format!("starting the simulation runtime: {e}")))?;
        let guard = runtime.enter();
        let r = Self::start_in_runtime(rig, opts, cells);
        drop(guard);
        r.map(|mut s| {
            s.runtime = Some(runtime);
            s
        })
    }

    /// A handle on the simulation's runtime (for tasks that talk to the simulated devices).
    pub fn handle(&self) -> Option<tokio::runtime::Handle> {
        self.runtime.as_ref().map(|r| r.handle().clone())
    }

    fn start_in_runtime(
        rig: &RigConfig,
        opts: &SimOptions,
        cells: Arc<DriveCells>,
    ) -> Result<Self, DeviceError> {
        let bench = Bench::with_noise(rig, opts.seed, opts.noise);
        let cal = *bench.calibration();
        let dt = bench.dt();
        let (tap_tx, tap_rx) = mpsc::unbounded_channel();
        let mut plant_task = None;
        let mut bench = Some(bench);

        let drive = match opts.drive {
            None => None,
            Some(on_virtual_bus) => {
                let mut cfg = MockDriveConfig::for_rig(opts.node, rig);
                if let Some(u) = opts.velocity_unit {
                    cfg.velocity.velocity_unit = u;
                }
                cfg.has_si_unit_velocity = opts.si_unit;
                let mut mock = MockDrive::new(
                    cfg,
                    bench
                        .take()
                        .ok_or(DeviceError::Sim("bench taken twice".into()))?,
                );
                if opts.board {
                    mock.set_sample_tap(tap_tx.clone());
                }
                mock.set_external_plant(opts.mode == SimMode::RealTime);
                let (transport, spec, device): (Arc<dyn CanTransport>, String, _) =
                    if on_virtual_bus {
                        let name = format!("legd-sim-{}", std::process::id());
                        (
                            Arc::new(VirtualBus::join(&name)),
                            format!("virtual:{name}"),
                            None,
                        )
                    } else {
                        let pty = open_raw_pty().map_err(|e| DeviceError::Sim(e.to_string()))?;
                        let stream = FdStream::new(pty.controller)
                            .map_err(|e| DeviceError::Sim(format!("SLCAN pty: {e}")))?;
                        (
                            Arc::new(SlcanTransport::without_setup(stream, "sim-drive".into())),
                            format!("slcan:{}", pty.path.display()),
                            Some(pty.device),
                        )
                    };
                let handle = spawn_mock_drive(transport, mock);
                Some(SimDrive {
                    spec,
                    handle,
                    _pty_device: device,
                })
            }
        };
        // Real-time plant: the drive's (shared with the board) or the board's own.
        if opts.mode == SimMode::RealTime {
            if let Some(d) = &drive {
                plant_task = Some(spawn_realtime_drive_plant(d.handle.plant(), dt));
            } else if opts.board
                && let Some(b) = bench.take()
            {
                plant_task = Some(spawn_realtime_board_plant(b, tap_tx.clone(), cells));
            }
        } else if drive.is_none()
            && opts.board
            && let Some(b) = bench.take()
        {
            // Lock-step needs SYNCs from a simulated drive; without one the board's plant runs on
            // the wall clock.
            plant_task = Some(spawn_realtime_board_plant(b, tap_tx.clone(), cells));
        }
        drop(tap_tx);
        let board = if opts.board {
            let mock = MockSensorBoard::on_pty(&cal, BoardClock::default())
                .map_err(|e| DeviceError::Sim(e.to_string()))?;
            let path = mock.path().to_path_buf();
            let control = Arc::new(BoardControl::default());
            let task = tokio::spawn(board_writer(mock, tap_rx, control.clone(), opts.seed));
            Some(SimBoard {
                path,
                control,
                task,
            })
        } else {
            None
        };
        Ok(Self {
            runtime: None,
            drive,
            board,
            plant_task,
        })
    }

    /// What the simulated drive saw after an experiment: its CiA 402 state, whether it passed
    /// through Quick stop active, the torque it applied in its last plant steps and the set-point
    /// it held when it was stopped.
    pub fn drive_report(&self) -> Option<SimDriveReport> {
        let d = self.drive.as_ref()?;
        Some(d.handle.with(|m| {
            SimDriveReport {
                state: m.state(),
                quick_stop_seen: m
                    .transitions()
                    .iter()
                    .any(|(_, to)| *to == State::QuickStopActive),
                steps: m.torque_log().len() as u64,
                last_torques: m.torque_log().iter().rev().take(5).copied().collect(),
                torque_at_stop: m.torque_at_disable(),
            }
        }))
    }
}

/// The simulated drive's own account of an experiment's end.
#[derive(Debug, Clone, PartialEq)]
pub struct SimDriveReport {
    /// CiA 402 state at the end.
    pub state: State,
    /// It entered Quick stop active at some point.
    pub quick_stop_seen: bool,
    /// Plant steps taken.
    pub steps: u64,
    /// Torque applied in the last (up to 5) plant steps, newest first [N·m].
    pub last_torques: Vec<f64>,
    /// The set-point it held when a controlword last took it out of Operation enabled [N·m]: zero
    /// when the daemon's torque-zero command reached it before the stop (`None`: no controlword
    /// did — e.g. it faulted by itself).
    pub torque_at_stop: Option<f64>,
}
