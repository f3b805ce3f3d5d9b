//! A simulated sensor board: turns [`BenchSample`]s of the simulated bench into protocol frames
//! stamped by a board clock with an offset and a drift, and writes them into a pseudo-terminal so
//! that the real serial-port path reads them. It can damage the stream on purpose: garbage,
//! truncated frames, flipped bits, and closing the line.

use std::os::fd::OwnedFd;
use std::path::{Path, PathBuf};
use std::time::Duration;

use leg_estimator::bench::{Bench, BenchError, BenchSample};
use leg_estimator::sensors::calibration::Calibration;
use tokio::io::AsyncWriteExt;

use leg_drivers::can::fd_stream::FdStream;
use leg_drivers::pty::{PtyError, open_raw_pty};
use leg_drivers::sensor_board::frame::{self, SensorFrame, SensorPayload, StatusFlags};

/// The board's free-running clock relative to the bench's simulated time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoardClock {
    /// Board time at bench time zero [µs].
    pub offset_us: u64,
    /// Rate error: the board clock runs fast by this many parts per million.
    pub drift_ppm: f64,
}

impl Default for BoardClock {
    fn default() -> Self {
        Self {
            offset_us: 3_141_592,
            drift_ppm: 40.0,
        }
    }
}

impl BoardClock {
    /// Board timestamp [µs] of bench time `t_s`.
    pub fn board_us(&self, t_s: f64) -> u64 {
        let us = (t_s.max(0.0) * 1e6 * (1.0 + self.drift_ppm * 1e-6)).round() as u64;
        self.offset_us.saturating_add(us)
    }
}

/// Sans-IO model of the board's firmware: sequence counter, clock and payload packing.
#[derive(Debug, Clone)]
pub struct SimSensorBoard {
    clock: BoardClock,
    accel_scale: f32,
    gyro_scale: f32,
    shunt_max: u16,
    seq: u32,
    started: bool,
}

impl SimSensorBoard {
    /// A board reporting with the scales of `cal`, stamping with `clock`.
    pub fn new(cal: &Calibration, clock: BoardClock) -> Self {
        Self {
            clock,
            accel_scale: cal.accel_lsb as f32,
            gyro_scale: cal.gyro_lsb as f32,
            shunt_max: u16::try_from(cal.shunt_max_code).unwrap_or(u16::MAX),
            seq: 0,
            started: false,
        }
    }

    /// The board clock.
    pub fn clock(&self) -> BoardClock {
        self.clock
    }

    /// The frame for `s`; takes the next sequence number.
    pub fn frame(&mut self, s: &BenchSample) -> SensorFrame {
        let r = &s.raw;
        let hall = r.hall_counts.map(|c| u16::try_from(c).ok());
        let status = StatusFlags::default()
            .with(StatusFlags::IMU_FRESH, r.imu_fresh)
            .with(StatusFlags::HALL_PIVOT_FAULT, hall[0].is_none())
            .with(StatusFlags::HALL_KNEE_FAULT, hall[1].is_none())
            .with(
                StatusFlags::SHUNT_SATURATED,
                r.shunt_code == 0 || r.shunt_code >= self.shunt_max,
            )
            .with(StatusFlags::BOARD_RESET, !self.started);
        self.started = true;
        let f = SensorFrame {
            seq: self.seq,
            board_time_us: self.clock.board_us(s.t_s),
            payload: SensorPayload {
                accel_counts: r.accel_counts,
                gyro_counts: r.gyro_counts,
                accel_scale_m_s2: self.accel_scale,
                gyro_scale_rad_s: self.gyro_scale,
                hall_counts: hall.map(|h| h.unwrap_or(u16::MAX)),
                shunt_code: r.shunt_code,
                status,
            },
        };
        self.seq = self.seq.wrapping_add(1);
        f
    }
}

/// Errors of the mocked board.
#[derive(Debug, thiserror::Error)]
pub enum MockBoardError {
    /// The pty could not be created.
    #[error("mock sensor board: {0}")]
    Pty(#[from] PtyError),
    /// Writing to the pty failed (the line was closed).
    #[error("mock sensor board: writing to the pty: {0}")]
    Io(#[from] std::io::Error),
    /// The simulated bench failed.
    #[error("mock sensor board: {0}")]
    Bench(#[from] BenchError),
}

/// A simulated sensor board behind a pseudo-terminal. Open [`MockSensorBoard::path`] with the
/// real link (e.g. [`leg_drivers::sensor_board::SensorBoardLink::open`]).
#[derive(Debug)]
pub struct MockSensorBoard {
    /// The controller side of the pty (registered for reading only: see [`FdStream`]).
    out: Option<FdStream>,
    device: Option<OwnedFd>,
    path: PathBuf,
    board: SimSensorBoard,
}

impl MockSensorBoard {
    /// Create a pty and a board writing into it. Must be called within a tokio runtime.
    pub fn on_pty(cal: &Calibration, clock: BoardClock) -> Result<Self, MockBoardError> {
        let p = open_raw_pty()?;
        Ok(Self {
            out: Some(FdStream::new(p.controller)?),
            device: Some(p.device),
            path: p.path,
            board: SimSensorBoard::new(cal, clock),
        })
    }

    /// Path of the device side of the pty (what a client opens, like `/dev/ttyACM0`).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The firmware model (clock, sequence).
    pub fn board(&self) -> &SimSensorBoard {
        &self.board
    }

    async fn write(&mut self, bytes: &[u8]) -> Result<(), MockBoardError> {
        let out = self.out.as_mut().ok_or_else(|| {
            std::io::Error::new(std::io::ErrorKind::BrokenPipe, "line closed by the mock")
        })?;
        out.write_all(bytes).await?;
        Ok(())
    }

    /// Send the frame of `s` intact; returns what was sent.
    pub async fn send(&mut self, s: &BenchSample) -> Result<SensorFrame, MockBoardError> {
        let f = self.board.frame(s);
        self.write(&frame::encode_frame_vec(&f)).await?;
        Ok(f)
    }

    /// Send raw bytes (line noise).
    pub async fn send_garbage(&mut self, bytes: &[u8]) -> Result<(), MockBoardError> {
        self.write(bytes).await
    }

    /// Send only the first `keep` bytes of the frame of `s` (as if the board reset mid-frame). The
    /// frame consumes a sequence number; it is returned.
    pub async fn send_truncated(
        &mut self,
        s: &BenchSample,
        keep: usize,
    ) -> Result<SensorFrame, MockBoardError> {
        let f = self.board.frame(s);
        let w = frame::encode_frame_vec(&f);
        self.write(&w[..keep.min(w.len().saturating_sub(1))])
            .await?;
        Ok(f)
    }

    /// Send the frame of `s` with bit `bit` (counted from the first byte after the leading
    /// delimiter, modulo the encoded length) flipped. Returns the frame that was damaged.
    pub async fn send_bit_flipped(
        &mut self,
        s: &BenchSample,
        bit: usize,
    ) -> Result<SensorFrame, MockBoardError> {
        let f = self.board.frame(s);
        let mut w = frame::encode_frame_vec(&f);
        let inner = w.len() - 2;
        let bit = bit % (inner * 8);
        w[1 + bit / 8] ^= 1 << (bit % 8);
        self.write(&w).await?;
        Ok(f)
    }

    /// Step `bench` for `steps` periods with knee torque `torque(t)`, in real time (absolute
    /// deadlines on the bench's period; late frames go out together, as a buffered board's
    /// would), sending each sample's frame. Returns the frames sent, in order.
    pub async fn stream_bench(
        &mut self,
        bench: &mut Bench,
        steps: u64,
        torque: &mut dyn FnMut(f64) -> f64,
    ) -> Result<Vec<SensorFrame>, MockBoardError> {
        let start = tokio::time::Instant::now();
        let t0 = bench.time_s();
        let mut sent = Vec::with_capacity(steps as usize);
        let mut batch = Vec::new();
        for _ in 0..steps {
            let t = bench.time_s();
            let due = start + Duration::from_secs_f64((t - t0).max(0.0));
            if due > tokio::time::Instant::now() {
                if !batch.is_empty() {
                    self.write(&batch).await?;
                    batch.clear();
                }
                tokio::time::sleep_until(due).await;
            }
            let s = bench.step(torque(t))?;
            let f = self.board.frame(&s);
            frame::encode_frame(&f, &mut batch);
            sent.push(f);
        }
        if !batch.is_empty() {
            self.write(&batch).await?;
        }
        Ok(sent)
    }

    /// Consume the frame of `s` (its sequence number) without sending it, as a board whose frame
    /// was lost on the line. Returns the frame.
    pub fn drop_frame(&mut self, s: &BenchSample) -> SensorFrame {
        self.board.frame(s)
    }

    /// Step the board clock by `delta_us` from now on (a firmware clock fault).
    pub fn shift_clock(&mut self, delta_us: i64) {
        let c = &mut self.board.clock;
        c.offset_us = c.offset_us.saturating_add_signed(delta_us);
    }

    /// Close the line (the client then sees end of stream / EIO).
    pub fn close(&mut self) {
        self.out = None;
        self.device = None;
    }
}

#[cfg(test)]
mod tests {
    use leg_estimator::config::RigConfig;

    use super::*;
    use leg_drivers::sensor_board::Decoder;

    #[test]
    fn frames_carry_the_raw_readings_and_the_board_clock() {
        let cfg = RigConfig::default();
        let mut bench = Bench::new(&cfg, 7);
        let clock = BoardClock {
            offset_us: 1000,
            drift_ppm: 100.0,
        };
        let mut board = SimSensorBoard::new(bench.calibration(), clock);
        let mut dec = Decoder::new();
        for k in 0..50u32 {
            let s = bench.step(0.1).expect("bench step");
            let f = board.frame(&s);
            assert_eq!(f.seq, k);
            assert_eq!(f.board_time_us, clock.board_us(s.t_s));
            assert_eq!(f.payload.accel_counts, s.raw.accel_counts);
            assert_eq!(f.payload.gyro_counts, s.raw.gyro_counts);
            assert_eq!(f.payload.hall_counts.map(u32::from), s.raw.hall_counts);
            assert_eq!(f.payload.shunt_code, s.raw.shunt_code);
            assert_eq!(
                f.payload.status.contains(StatusFlags::IMU_FRESH),
                s.raw.imu_fresh
            );
            assert_eq!(f.payload.status.contains(StatusFlags::BOARD_RESET), k == 0);
            let a = f.payload.accel_m_s2();
            let want = s
                .raw
                .accel_counts
                .map(|c| bench.calibration().accel_m_s2(c));
            for i in 0..3 {
                assert!((a[i] - want[i]).abs() <= want[i].abs() * 1e-6 + 1e-9);
            }
            assert_eq!(dec.feed_collect(&frame::encode_frame_vec(&f)), vec![f]);
        }
        // 49 ms of bench time at +100 ppm.
        assert_eq!(clock.board_us(0.049), 1000 + 49_005);
    }
}
