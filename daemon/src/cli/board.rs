//! `leg board check`: commission the sensor board — a few seconds of samples with the leg at rest
//! and the drive disabled, judged by [`crate::board_check`]; a non-zero exit on what would spoil an
//! identification.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand, ValueEnum};
use leg_drivers::sensor_board::link::DEFAULT_BAUD;
use leg_drivers::sensor_board::{ReceivedSample, SensorBoardLink};
use leg_estimator::RigConfig;
use leg_estimator::bench::Bench;
use leg_estimator::sensors::calibration::Calibration;
use leg_mock_devices::sensor_board::{BoardClock, MockSensorBoard};

use crate::board_check::assess;

/// Arguments of `leg board`.
#[derive(Debug, Args)]
pub struct BoardArgs {
    /// What to do with the board.
    #[command(subcommand)]
    pub command: BoardCommand,
}

/// `leg board` subcommands.
#[derive(Debug, Subcommand)]
pub enum BoardCommand {
    /// Listen to the board for a few seconds (leg at rest, drive disabled) and check what an
    /// identification needs: rate, line errors, clock, Hall zeros, IMU at rest, shunt offset.
    Check(BoardCheckArgs),
}

/// A fault the simulated board can be asked to make (tests and demonstrations).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum BoardFault {
    /// Every 50th frame with a flipped bit (a CRC error).
    Crc,
    /// Every 50th frame lost.
    Drop,
    /// The IMU repeats one reading.
    StuckImu,
    /// The board clock steps 0.5 s forward half-way through.
    ClockJump,
}

/// Arguments of `leg board check`.
#[derive(Debug, Args)]
pub struct BoardCheckArgs {
    /// The board's serial port (e.g. /dev/ttyUSB0), or `sim` for the simulated board.
    #[arg(long, alias = "board")]
    pub port: String,
    /// Baud rate of the port.
    #[arg(long, default_value_t = DEFAULT_BAUD)]
    pub baud: u32,
    /// Seconds to listen.
    #[arg(long, default_value_t = 3.0)]
    pub seconds: f64,
    /// Rig configuration (calibration, control rate, g); defaults to the embedded rig.
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Faults of the simulated board (`--port sim` only). Repeatable.
    #[arg(long = "inject", value_enum, hide = true)]
    pub inject: Vec<BoardFault>,
}

/// Run `leg board`.
pub fn run(a: &BoardArgs) -> Result<()> {
    match &a.command {
        BoardCommand::Check(c) => check(c),
    }
}

fn check(a: &BoardCheckArgs) -> Result<()> {
    if !(a.seconds > 0.0 && a.seconds <= 600.0) {
        bail!("--seconds must be in (0, 600], got {}", a.seconds);
    }
    let rig = RigConfig::load_or_default(a.rig.as_deref())?;
    let sim = a.port == "sim";
    if !sim && !a.inject.is_empty() {
        bail!("--inject needs the simulated board (--port sim)");
    }
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the I/O runtime")?;
    let cal = Calibration::from_config(&rig);
    let (samples, stats, listened) = rt.block_on(async {
        let mut feeder = None;
        let link = if sim {
            let (path, task) = simulated_board(&rig, a.seconds, &a.inject)?;
            feeder = Some(task);
            SensorBoardLink::open(&path, a.baud)?
        } else {
            SensorBoardLink::open(&a.port, a.baud)?
        };
        let (samples, listened) = listen(link, a.seconds).await;
        if let Some(t) = feeder {
            t.abort();
        }
        anyhow::Ok((samples.0, samples.1, listened))
    })?;
    println!(
        "sensor board on {}: {} samples in {listened:.1} s",
        if sim {
            "the simulated board"
        } else {
            a.port.as_str()
        },
        samples.len()
    );
    let report = assess(&samples, &stats, listened, &rig, &cal);
    print!("{}", report.text());
    if !report.passed() {
        bail!("the sensor board would spoil an identification (see the FAIL lines)");
    }
    Ok(())
}

/// Every sample for `seconds` (after the first), and the link's counters.
async fn listen(
    mut link: SensorBoardLink,
    seconds: f64,
) -> (
    (Vec<ReceivedSample>, leg_drivers::sensor_board::LinkStats),
    f64,
) {
    let mut samples = Vec::new();
    let first = tokio::time::timeout(Duration::from_secs(5), link.recv()).await;
    let t0 = Instant::now();
    if let Ok(Some(s)) = first {
        samples.push(s);
        let end = tokio::time::Instant::now() + Duration::from_secs_f64(seconds);
        while let Ok(Some(s)) = tokio::time::timeout_at(end, link.recv()).await {
            samples.push(s);
        }
    }
    let listened = t0.elapsed().as_secs_f64();
    ((samples, link.stats()), listened)
}

/// The simulated board on a pseudo-terminal, the leg at rest, streaming in real time with the
/// `faults` asked for; its port and its task.
fn simulated_board(
    rig: &RigConfig,
    seconds: f64,
    faults: &[BoardFault],
) -> Result<(PathBuf, tokio::task::JoinHandle<()>)> {
    let mut bench = Bench::new(rig, 1);
    let mut board = MockSensorBoard::on_pty(bench.calibration(), BoardClock::default())?;
    let path = board.path().to_path_buf();
    let faults = faults.to_vec();
    let rate_hz = rig.simulation.rate_hz;
    let steps = ((seconds + 1.0) * rate_hz).ceil() as u64;
    let task = tokio::spawn(async move {
        let start = tokio::time::Instant::now();
        let mut stuck = None;
        for k in 0..steps {
            let due = start + Duration::from_secs_f64(k as f64 / rate_hz);
            tokio::time::sleep_until(due).await;
            let Ok(mut s) = bench.step(0.0) else { return };
            if faults.contains(&BoardFault::StuckImu) {
                let held = *stuck.get_or_insert((s.raw.accel_counts, s.raw.gyro_counts));
                (s.raw.accel_counts, s.raw.gyro_counts) = held;
            }
            if faults.contains(&BoardFault::ClockJump) && k == steps / 2 {
                board.shift_clock(500_000);
            }
            let every_50th = k % 50 == 49;
            let sent = if faults.contains(&BoardFault::Drop) && every_50th {
                board.drop_frame(&s);
                Ok(())
            } else if faults.contains(&BoardFault::Crc) && every_50th {
                board.send_bit_flipped(&s, 8 * 24 + 3).await.map(|_| ())
            } else {
                board.send(&s).await.map(|_| ())
            };
            if sent.is_err() {
                return;
            }
        }
    });
    Ok((path, task))
}
