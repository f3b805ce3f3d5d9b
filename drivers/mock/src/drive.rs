//! A simulated CiA 402 drive node, driven by the simulated bench, reachable over any CAN transport.
//!
//! [`MockDrive`] is sans-IO: frames in, frames out, plus a timer for heartbeats. It answers SDO
//! (expedited and segmented, with the standard abort codes), NMT, produces heartbeats (0x1017),
//! applies RPDO set-points, and on every SYNC steps the [`Bench`] with the torque the CiA 402 state
//! allows, then sends the mapped TPDOs with the bench's readings (`raw.optical_counts` → 0x6064,
//! knee rate → 0x606C in motor rpm, shunt torque → 0x6077 in ‰, shunt current → 0x6078 in mA).
//! Faults can be injected: EMCY + Fault state, heartbeat loss, a refused transition, SDO protocol
//! errors. [`spawn_mock_drive`] runs it on a transport.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use leg_estimator::bench::{Bench, BenchSample};

use leg_drivers::can::{CanError, CanFrame, CanTransport};
use leg_drivers::canopen::NodeId;
use leg_drivers::canopen::abort::AbortCode;
use leg_drivers::canopen::cob::{CobKind, SYNC, classify};
use leg_drivers::canopen::emcy::Emergency;
use leg_drivers::canopen::nmt::{NmtCommand, NmtState};
use leg_drivers::canopen::pdo::{COB_INVALID, MappedObject, sign_extend};
use leg_drivers::canopen::sdo::abort_bytes;
use leg_drivers::cia402::State;
use leg_drivers::cia402::device::DeviceStateMachine;
use leg_drivers::cia402::objects as od;

/// Access rights of an object.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    /// Read only.
    Ro,
    /// Write only.
    Wo,
    /// Read and write.
    Rw,
}

#[derive(Debug, Clone)]
struct Entry {
    data: Vec<u8>,
    access: Access,
    /// Fixed size in bytes for numeric types; `None` for strings / domains (any length up to 64).
    size: Option<usize>,
    mappable: bool,
}

/// SDO protocol faults the mock can produce, to exercise the client's abort paths.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SdoFault {
    /// Behave correctly.
    None,
    /// Never answer SDO requests (client times out).
    Silent,
    /// Answer every request with an unknown command specifier.
    BadCommand,
    /// Send upload segments with the toggle bit not alternated.
    WrongToggle,
    /// Announce a segmented upload size smaller than the data sent.
    ShortSize,
    /// Abort every request with this code.
    AbortAll(AbortCode),
}

/// Static settings of the mocked drive.
#[derive(Debug, Clone)]
pub struct MockDriveConfig {
    /// Node id.
    pub node: NodeId,
    /// Rated torque 0x6076 [mN·m].
    pub rated_torque_mnm: u32,
    /// Gear ratio used to refer motor torque to the knee.
    pub gear_ratio: f64,
    /// Identity 0x1018 (vendor, product, revision, serial).
    pub identity: [u32; 4],
    /// Device name 0x1008 (longer than 4 bytes: read by segmented upload).
    pub device_name: String,
    /// Heartbeat period before the master configures 0x1017 [ms] (0: none).
    pub initial_heartbeat_ms: u16,
    /// The units this drive reports velocity actual 0x606C in.
    pub velocity: leg_estimator::config::DriveProfile,
    /// Whether the drive has 0x60A9 (SI unit velocity) saying so; many drives without the factor
    /// group have none.
    pub has_si_unit_velocity: bool,
    /// The factor group the drive reports, if any: encoder increments per motor revolution
    /// (0x608F:1 with 0x608F:2 = 1) and the gear ratio as motor : shaft revolutions (0x6091).
    pub factor_group: Option<(u32, (u32, u32))>,
}

/// The SI unit code (0x60A9) the mocked drive gives for `profile`: rpm with its exponent
/// (`EE B4 47 00`), or for increments per second `EE B5 03 00`, a code that is not rpm.
pub fn si_unit_velocity_code(profile: &leg_estimator::config::DriveProfile) -> u32 {
    let exponent = u32::from(profile.velocity_exponent as u8) << 24;
    match profile.velocity_unit {
        leg_estimator::config::VelocityUnit::Rpm => exponent | 0x00B4_4700,
        leg_estimator::config::VelocityUnit::IncrementsPerS => exponent | 0x00B5_0300,
    }
}

impl MockDriveConfig {
    /// A drive matching the rig: rated torque and gear ratio from the rig's motor section.
    pub fn for_rig(node: NodeId, rig: &leg_estimator::RigConfig) -> Self {
        Self {
            node,
            rated_torque_mnm: rig.motor.rated_torque_mnm.round().max(1.0) as u32,
            gear_ratio: rig.motor.gear_ratio,
            identity: [0x0000_00FB, 0x0402_0001, 0x0001_0000, 0x1234_5678],
            device_name: "leg mock CiA 402 drive".into(),
            initial_heartbeat_ms: 0,
            velocity: rig.drive.clone(),
            has_si_unit_velocity: true,
            factor_group: Some((
                rig.sensors.optical.counts_per_rev,
                ((rig.motor.gear_ratio * 1000.0).round() as u32, 1000),
            )),
        }
    }
}

#[derive(Debug, Clone)]
enum SdoSession {
    Idle,
    Upload {
        data: Vec<u8>,
        offset: usize,
        toggle: bool,
    },
    Download {
        index: u16,
        sub: u8,
        size: usize,
        data: Vec<u8>,
        toggle: bool,
    },
}

/// The simulated drive node.
pub struct MockDrive {
    cfg: MockDriveConfig,
    bench: Bench,
    od: BTreeMap<(u16, u8), Entry>,
    nmt: NmtState,
    sm: DeviceStateMachine,
    session: SdoSession,
    sdo_fault: SdoFault,
    next_heartbeat: Option<Instant>,
    heartbeat_stopped: bool,
    silent: bool,
    syncs: u64,
    last_sample: Option<BenchSample>,
    torque_log: Vec<f64>,
    rpdo_count: u64,
    /// Every plant sample is also sent here (the simulated sensor board reads the same plant).
    sample_tap: Option<tokio::sync::mpsc::UnboundedSender<BenchSample>>,
    /// The plant is stepped by [`MockDrive::step_plant`] from outside (real-time mode), not on SYNC.
    external_plant: bool,
    /// Reception time of the last RPDO (deadline monitoring, 0x1400:05).
    last_rpdo_at: Option<Instant>,
    /// The RPDO deadline expired (EMCY 0x8250 sent); cleared by a new RPDO after a fault reset.
    rpdo_timed_out: bool,
    /// The target torque it held when a controlword last took it out of Operation enabled [N·m].
    torque_at_disable: Option<f64>,
}

/// EMCY code of an RPDO deadline (event timer 0x1400:05) expiry: "RPDO timeout" (CiA 301).
pub const EMCY_RPDO_TIMEOUT: u16 = 0x8250;

fn entry(data: Vec<u8>, access: Access, mappable: bool) -> Entry {
    let size = Some(data.len());
    Entry {
        data,
        access,
        size,
        mappable,
    }
}

impl MockDrive {
    /// A drive in Not ready to switch on / initialising, wrapping `bench`.
    pub fn new(cfg: MockDriveConfig, bench: Bench) -> Self {
        use Access::*;
        let mut od = BTreeMap::new();
        let mut put = |i: u16, s: u8, e: Entry| {
            od.insert((i, s), e);
        };
        put(
            0x1000,
            0,
            entry(0x0002_0192u32.to_le_bytes().to_vec(), Ro, false),
        );
        put(od::ERROR_REGISTER, 0, entry(vec![0], Ro, false));
        put(
            od::DEVICE_NAME,
            0,
            Entry {
                data: cfg.device_name.as_bytes().to_vec(),
                access: Ro,
                size: None,
                mappable: false,
            },
        );
        put(
            od::PRODUCER_HEARTBEAT,
            0,
            entry(cfg.initial_heartbeat_ms.to_le_bytes().to_vec(), Rw, false),
        );
        put(od::IDENTITY, 0, entry(vec![4], Ro, false));
        for (k, v) in cfg.identity.iter().enumerate() {
            put(
                od::IDENTITY,
                (k + 1) as u8,
                entry(v.to_le_bytes().to_vec(), Ro, false),
            );
        }
        // PDO communication and mapping parameters: RPDO1..4, TPDO1..4, all invalid at boot.
        for n in 0..4u16 {
            for (comm, map, base) in [
                (0x1400 + n, 0x1600 + n, 0x200 + 0x100 * n),
                (0x1800 + n, 0x1A00 + n, 0x180 + 0x100 * n),
            ] {
                let cob = (u32::from(base) + u32::from(cfg.node.get())) | COB_INVALID;
                put(comm, 0, entry(vec![5], Ro, false));
                put(comm, 1, entry(cob.to_le_bytes().to_vec(), Rw, false));
                put(comm, 2, entry(vec![0xFF], Rw, false));
                // Event timer: for an RPDO the deadline of its monitoring [ms] (0 = off).
                put(comm, 5, entry(vec![0; 2], Rw, false));
                put(map, 0, entry(vec![0], Rw, false));
                for s in 1..=8u8 {
                    put(map, s, entry(vec![0; 4], Rw, false));
                }
            }
        }
        put(od::ERROR_CODE, 0, entry(vec![0; 2], Ro, false));
        put(od::CONTROLWORD, 0, entry(vec![0; 2], Rw, true));
        put(od::STATUSWORD, 0, entry(vec![0; 2], Ro, true));
        put(od::MODES_OF_OPERATION, 0, entry(vec![0], Rw, true));
        put(od::MODES_DISPLAY, 0, entry(vec![0], Ro, true));
        put(od::POSITION_ACTUAL, 0, entry(vec![0; 4], Ro, true));
        put(od::VELOCITY_ACTUAL, 0, entry(vec![0; 4], Ro, true));
        if let Some((increments, (motor, shaft))) = cfg.factor_group {
            put(od::ENCODER_RESOLUTION, 0, entry(vec![2], Ro, false));
            put(
                od::ENCODER_RESOLUTION,
                1,
                entry(increments.to_le_bytes().to_vec(), Ro, false),
            );
            put(
                od::ENCODER_RESOLUTION,
                2,
                entry(1u32.to_le_bytes().to_vec(), Ro, false),
            );
            put(od::GEAR_RATIO, 0, entry(vec![2], Ro, false));
            put(
                od::GEAR_RATIO,
                1,
                entry(motor.to_le_bytes().to_vec(), Ro, false),
            );
            put(
                od::GEAR_RATIO,
                2,
                entry(shaft.to_le_bytes().to_vec(), Ro, false),
            );
        }
        if cfg.has_si_unit_velocity {
            put(
                od::SI_UNIT_VELOCITY,
                0,
                entry(
                    si_unit_velocity_code(&cfg.velocity).to_le_bytes().to_vec(),
                    Ro,
                    false,
                ),
            );
        }
        put(od::TARGET_TORQUE, 0, entry(vec![0; 2], Rw, true));
        put(
            od::MAX_TORQUE,
            0,
            entry(1000u16.to_le_bytes().to_vec(), Rw, true),
        );
        put(
            od::RATED_TORQUE,
            0,
            entry(cfg.rated_torque_mnm.to_le_bytes().to_vec(), Ro, false),
        );
        put(od::TORQUE_ACTUAL, 0, entry(vec![0; 2], Ro, true));
        put(od::CURRENT_ACTUAL, 0, entry(vec![0; 2], Ro, true));
        // A write-only command object and a writable domain (segmented downloads).
        put(0x2000, 0, entry(vec![0; 4], Wo, false));
        put(
            0x2001,
            0,
            Entry {
                data: Vec::new(),
                access: Rw,
                size: None,
                mappable: false,
            },
        );
        Self {
            cfg,
            bench,
            od,
            nmt: NmtState::PreOperational,
            sm: DeviceStateMachine::new(),
            session: SdoSession::Idle,
            sdo_fault: SdoFault::None,
            next_heartbeat: None,
            heartbeat_stopped: false,
            silent: false,
            syncs: 0,
            last_sample: None,
            torque_log: Vec::new(),
            rpdo_count: 0,
            sample_tap: None,
            external_plant: false,
            last_rpdo_at: None,
            rpdo_timed_out: false,
            torque_at_disable: None,
        }
    }

    /// Node id.
    pub fn node(&self) -> NodeId {
        self.cfg.node
    }

    /// Boot: send the boot-up message, enter pre-operational and Switch on disabled.
    pub fn boot(&mut self, now: Instant) -> Vec<CanFrame> {
        self.sm.reset();
        self.sm.initialised();
        self.nmt = NmtState::PreOperational;
        self.schedule_heartbeat(now);
        vec![CanFrame::fixed(
            self.cfg.node.heartbeat(),
            &[NmtState::BootUp.to_byte()],
        )]
    }

    fn heartbeat_period(&self) -> Option<Duration> {
        let ms = self.u16_at(od::PRODUCER_HEARTBEAT, 0);
        (ms > 0).then(|| Duration::from_millis(u64::from(ms)))
    }

    fn schedule_heartbeat(&mut self, now: Instant) {
        self.next_heartbeat = self.heartbeat_period().map(|p| now + p);
    }

    /// The current CiA 402 state.
    pub fn state(&self) -> State {
        self.sm.state()
    }

    /// Every CiA 402 state change so far.
    pub fn transitions(&self) -> &[(State, State)] {
        self.sm.transitions()
    }

    /// Current NMT state.
    pub fn nmt_state(&self) -> NmtState {
        self.nmt
    }

    /// SYNCs processed while operational.
    pub fn syncs(&self) -> u64 {
        self.syncs
    }

    /// RPDOs applied.
    pub fn rpdos(&self) -> u64 {
        self.rpdo_count
    }

    /// Knee torque applied to the bench at each SYNC [N·m].
    pub fn torque_log(&self) -> &[f64] {
        &self.torque_log
    }

    /// The target torque the drive held when a controlword last took it out of Operation enabled
    /// [N·m] (`None`: none did — never enabled, or it left by its own fault, which removes torque
    /// by itself). The controlword of an RPDO is mapped before its torque, so a frame that both
    /// stops and zeroes the drive counts with the torque it replaces: zero here means a zero
    /// set-point reached the drive before the command that stopped it.
    pub fn torque_at_disable(&self) -> Option<f64> {
        self.torque_at_disable
    }

    /// The bench sample of the last SYNC.
    pub fn last_sample(&self) -> Option<&BenchSample> {
        self.last_sample.as_ref()
    }

    /// Raw little-endian value of an object, if present.
    pub fn object(&self, index: u16, sub: u8) -> Option<&[u8]> {
        self.od.get(&(index, sub)).map(|e| e.data.as_slice())
    }

    fn u16_at(&self, index: u16, sub: u8) -> u16 {
        self.object(index, sub)
            .and_then(|d| d.get(..2))
            .map_or(0, |b| u16::from_le_bytes([b[0], b[1]]))
    }

    fn u32_at(&self, index: u16, sub: u8) -> u32 {
        self.object(index, sub)
            .and_then(|d| d.get(..4))
            .map_or(0, |b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    fn set(&mut self, index: u16, sub: u8, data: &[u8]) {
        if let Some(e) = self.od.get_mut(&(index, sub)) {
            e.data = data.to_vec();
        }
    }

    /// Make the drive produce SDO protocol faults.
    pub fn set_sdo_fault(&mut self, f: SdoFault) {
        self.sdo_fault = f;
    }

    /// Make the state machine ignore commands that would leave `state` (a refused transition).
    pub fn refuse_leaving(&mut self, state: Option<State>) {
        self.sm.refuse_leaving(state);
    }

    /// Stop producing heartbeats (the node otherwise keeps working).
    pub fn stop_heartbeat(&mut self) {
        self.heartbeat_stopped = true;
    }

    /// Go completely silent (a crashed or disconnected drive): no heartbeats, no SDO or PDO answers.
    pub fn go_silent(&mut self) {
        self.silent = true;
        self.heartbeat_stopped = true;
    }

    /// Signal an error: EMCY with `code`, error register and 0x603F set, state machine to Fault.
    pub fn inject_fault(&mut self, code: u16) -> Vec<CanFrame> {
        let class_bit = match code >> 12 {
            0x2 => 0x02,
            0x3 => 0x04,
            0x4 => 0x08,
            0x8 => 0x10,
            _ => 0x00,
        };
        let register = 0x01 | class_bit;
        self.set(od::ERROR_REGISTER, 0, &[register]);
        self.set(od::ERROR_CODE, 0, &code.to_le_bytes());
        self.sm.fault();
        let e = Emergency {
            code,
            register,
            vendor: [0; 5],
        };
        vec![CanFrame::fixed(self.cfg.node.emcy(), &e.encode())]
    }

    /// Send every plant sample to `tap` as well (the simulated sensor board of the same bench).
    pub fn set_sample_tap(&mut self, tap: tokio::sync::mpsc::UnboundedSender<BenchSample>) {
        self.sample_tap = Some(tap);
    }

    /// Step the plant from outside with [`MockDrive::step_plant`] (real-time mode) instead of once per
    /// SYNC (lock-step mode, the default).
    pub fn set_external_plant(&mut self, external: bool) {
        self.external_plant = external;
    }

    /// Step the bench one period with the torque the drive currently applies, update the actual
    /// values (0x6064, 0x606C, 0x6077, 0x6078) and hand the sample to the tap. A failed bench step
    /// puts the drive in Fault; the EMCY to send is returned as the error.
    pub fn step_plant(&mut self) -> Result<BenchSample, Vec<CanFrame>> {
        let tau = self.applied_torque_nm();
        let Ok(sample) = self.bench.step(tau) else {
            return Err(self.inject_fault(0x6100));
        };
        self.torque_log.push(tau);
        let rated_knee = f64::from(self.cfg.rated_torque_mnm) * 1e-3 * self.cfg.gear_ratio;
        let pos = sample
            .raw
            .optical_counts
            .clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32;
        let per_unit = self.cfg.velocity.knee_rad_s_per_unit(
            self.cfg.gear_ratio,
            self.bench.calibration().optical_counts_per_rad,
        );
        let velocity = (sample.truth.qd[1] / per_unit)
            .round()
            .clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32;
        let torque = (sample.si.tau2_meas_nm / rated_knee * 1000.0)
            .round()
            .clamp(-32767.0, 32767.0) as i16;
        let ma = (sample.si.current_a * 1000.0)
            .round()
            .clamp(-32767.0, 32767.0) as i16;
        self.set(od::POSITION_ACTUAL, 0, &pos.to_le_bytes());
        self.set(od::VELOCITY_ACTUAL, 0, &velocity.to_le_bytes());
        self.set(od::TORQUE_ACTUAL, 0, &torque.to_le_bytes());
        self.set(od::CURRENT_ACTUAL, 0, &ma.to_le_bytes());
        self.last_sample = Some(sample);
        if let Some(tap) = &self.sample_tap {
            let _ = tap.send(sample);
        }
        Ok(sample)
    }

    /// The time of the simulated bench [s].
    pub fn plant_time_s(&self) -> f64 {
        self.bench.time_s()
    }

    fn rpdo_deadline(&self) -> Option<Instant> {
        let ms = self.u16_at(0x1400, 5);
        if ms == 0 || self.rpdo_timed_out || self.sm.state() != State::OperationEnabled {
            return None;
        }
        self.last_rpdo_at
            .map(|t| t + Duration::from_millis(u64::from(ms)))
    }

    /// When [`MockDrive::poll`] should next be called.
    pub fn next_deadline(&self) -> Option<Instant> {
        let hb = if self.heartbeat_stopped {
            None
        } else {
            self.next_heartbeat
        };
        match (hb, self.rpdo_deadline()) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }

    /// Timers: heartbeat production and RPDO deadline monitoring (an expired deadline sends EMCY
    /// 0x8250 and puts the drive in Fault, which removes the torque).
    pub fn poll(&mut self, now: Instant) -> Vec<CanFrame> {
        let mut out = Vec::new();
        if let Some(due) = self.rpdo_deadline()
            && now >= due
        {
            self.rpdo_timed_out = true;
            out.extend(self.inject_fault(EMCY_RPDO_TIMEOUT));
        }
        if self.heartbeat_stopped {
            return out;
        }
        if let (Some(due), Some(p)) = (self.next_heartbeat, self.heartbeat_period())
            && now >= due
        {
            out.push(CanFrame::fixed(
                self.cfg.node.heartbeat(),
                &[self.nmt.to_byte()],
            ));
            let mut next = due + p;
            if next <= now {
                next = now + p;
            }
            self.next_heartbeat = Some(next);
        }
        out
    }

    /// Handle a received frame; returns the frames to send in answer.
    pub fn on_frame(&mut self, f: &CanFrame, now: Instant) -> Vec<CanFrame> {
        if self.silent || f.is_extended() || f.is_remote() {
            return Vec::new();
        }
        let node = self.cfg.node;
        match classify(f.id()) {
            CobKind::Nmt => self.on_nmt(f.data(), now),
            CobKind::Sync if f.id() == u32::from(SYNC) => self.on_sync(),
            CobKind::SdoRx(n) if n == node => self.on_sdo(f.data(), now),
            CobKind::Rpdo(_, n) if n == node => {
                self.on_rpdo(f);
                if self.nmt == NmtState::Operational {
                    self.last_rpdo_at = Some(now);
                    if self.sm.state() == State::OperationEnabled {
                        self.rpdo_timed_out = false;
                    }
                }
                Vec::new()
            }
            _ => Vec::new(),
        }
    }

    fn on_nmt(&mut self, d: &[u8], now: Instant) -> Vec<CanFrame> {
        if d.len() != 2 || (d[1] != 0 && d[1] != self.cfg.node.get()) {
            return Vec::new();
        }
        match NmtCommand::from_specifier(d[0]) {
            Some(NmtCommand::Start) => self.nmt = NmtState::Operational,
            Some(NmtCommand::Stop) => self.nmt = NmtState::Stopped,
            Some(NmtCommand::EnterPreOperational) => self.nmt = NmtState::PreOperational,
            Some(NmtCommand::ResetNode | NmtCommand::ResetCommunication) => return self.boot(now),
            None => {}
        }
        Vec::new()
    }

    fn pdo_mapping(&self, map_index: u16) -> Vec<MappedObject> {
        let n = self
            .object(map_index, 0)
            .and_then(|d| d.first().copied())
            .unwrap_or(0);
        (1..=n)
            .map(|s| MappedObject::from_entry(self.u32_at(map_index, s)))
            .collect()
    }

    fn on_rpdo(&mut self, f: &CanFrame) {
        if self.nmt != NmtState::Operational {
            return;
        }
        for k in 0..4u16 {
            let cob = self.u32_at(0x1400 + k, 1);
            if cob & COB_INVALID != 0 || cob != f.id() {
                continue;
            }
            let objs = self.pdo_mapping(0x1600 + k);
            let total: usize = objs.iter().map(|o| usize::from(o.bits / 8)).sum();
            if total != f.data().len() {
                return;
            }
            let mut at = 0;
            for o in objs {
                let n = usize::from(o.bits / 8);
                let bytes = f.data()[at..at + n].to_vec();
                at += n;
                self.write_object(o.index, o.subindex, &bytes);
            }
            self.rpdo_count += 1;
        }
    }

    fn write_object(&mut self, index: u16, sub: u8, data: &[u8]) {
        self.set(index, sub, data);
        match index {
            od::CONTROLWORD if data.len() == 2 => {
                let before = self.sm.state();
                let was_fault = before == State::Fault;
                self.sm.apply(u16::from_le_bytes([data[0], data[1]]));
                if before == State::OperationEnabled && self.sm.state() != before {
                    self.torque_at_disable = Some(self.target_torque_nm());
                }
                if was_fault && self.sm.state() != State::Fault {
                    self.set(od::ERROR_REGISTER, 0, &[0]);
                    self.set(od::ERROR_CODE, 0, &[0, 0]);
                }
            }
            od::MODES_OF_OPERATION => self.set(od::MODES_DISPLAY, 0, data),
            _ => {}
        }
    }

    fn applied_torque_nm(&self) -> f64 {
        let mode_cst = self
            .object(od::MODES_DISPLAY, 0)
            .and_then(|d| d.first())
            .map(|&b| b as i8)
            == Some(od::MODE_CST);
        if self.sm.state() != State::OperationEnabled || !mode_cst {
            return 0.0;
        }
        self.target_torque_nm()
    }

    /// The target torque object (0x6071, clamped by 0x6072) in N·m at the knee, whatever the state.
    fn target_torque_nm(&self) -> f64 {
        let target = self.u16_at(od::TARGET_TORQUE, 0) as i16;
        let max = i32::from(self.u16_at(od::MAX_TORQUE, 0).min(i16::MAX as u16));
        let permille = i32::from(target).clamp(-max, max);
        f64::from(permille)
            * 1e-3
            * f64::from(self.cfg.rated_torque_mnm)
            * 1e-3
            * self.cfg.gear_ratio
    }

    fn on_sync(&mut self) -> Vec<CanFrame> {
        if self.nmt != NmtState::Operational {
            return Vec::new();
        }
        if !self.external_plant
            && let Err(emcy) = self.step_plant()
        {
            return emcy;
        }
        self.syncs += 1;
        let mut out = Vec::new();
        for k in 0..4u16 {
            let cob = self.u32_at(0x1800 + k, 1);
            let tt = self
                .object(0x1800 + k, 2)
                .and_then(|d| d.first().copied())
                .unwrap_or(0xFF);
            if cob & COB_INVALID != 0
                || !(1..=240).contains(&tt)
                || !self.syncs.is_multiple_of(u64::from(tt))
            {
                continue;
            }
            let mut data = Vec::with_capacity(8);
            for o in self.pdo_mapping(0x1A00 + k) {
                let n = usize::from(o.bits / 8);
                let v = self.read_object(o.index, o.subindex).unwrap_or_default();
                data.extend((0..n).map(|i| v.get(i).copied().unwrap_or(0)));
            }
            if data.len() <= 8 {
                out.push(CanFrame::fixed((cob & 0x7FF) as u16, &data));
            }
        }
        out
    }

    fn read_object(&self, index: u16, sub: u8) -> Option<Vec<u8>> {
        if index == od::STATUSWORD && sub == 0 {
            return Some(self.sm.statusword().to_le_bytes().to_vec());
        }
        self.object(index, sub).map(<[u8]>::to_vec)
    }

    fn sdo_reply(&self, b: [u8; 8]) -> Vec<CanFrame> {
        vec![CanFrame::fixed(self.cfg.node.sdo_tx(), &b)]
    }

    fn sdo_abort(&mut self, index: u16, sub: u8, code: AbortCode) -> Vec<CanFrame> {
        self.session = SdoSession::Idle;
        self.sdo_reply(abort_bytes(index, sub, code))
    }

    fn check_access(&self, index: u16, sub: u8, write: bool) -> Result<&Entry, AbortCode> {
        let Some(e) = self.od.get(&(index, sub)) else {
            let index_exists = self.od.range((index, 0)..=(index, 255)).next().is_some();
            return Err(if index_exists {
                AbortCode::NO_SUBINDEX
            } else {
                AbortCode::NO_OBJECT
            });
        };
        match (write, e.access) {
            (true, Access::Ro) => Err(AbortCode::READ_ONLY),
            (false, Access::Wo) => Err(AbortCode::WRITE_ONLY),
            _ => Ok(e),
        }
    }

    /// Check a write's value; returns the abort code for an invalid one.
    fn validate_write(&self, index: u16, sub: u8, data: &[u8]) -> Result<(), AbortCode> {
        let e = self.check_access(index, sub, true)?;
        match e.size {
            Some(n) if data.len() > n => return Err(AbortCode::LENGTH_TOO_HIGH),
            Some(n) if data.len() < n => return Err(AbortCode::LENGTH_TOO_LOW),
            None if data.len() > 64 => return Err(AbortCode::LENGTH_TOO_HIGH),
            _ => {}
        }
        let is_pdo_comm = (0x1400..0x1404).contains(&index) || (0x1800..0x1804).contains(&index);
        let is_pdo_map = (0x1600..0x1604).contains(&index) || (0x1A00..0x1A04).contains(&index);
        if (is_pdo_comm || is_pdo_map) && self.nmt == NmtState::Operational {
            return Err(AbortCode::DEVICE_STATE);
        }
        if is_pdo_map {
            let comm = index - 0x200;
            let valid = self.u32_at(comm, 1) & COB_INVALID == 0;
            if valid {
                // CiA 301: the mapping may only change while the PDO is invalid.
                return Err(AbortCode::UNSUPPORTED_ACCESS);
            }
            if sub == 0 {
                let n = data[0];
                if n > 8 {
                    return Err(AbortCode::PDO_TOO_LONG);
                }
                let bits: u32 = (1..=n)
                    .map(|s| u32::from(MappedObject::from_entry(self.u32_at(index, s)).bits))
                    .sum();
                if bits > 64 {
                    return Err(AbortCode::PDO_TOO_LONG);
                }
            } else {
                let current = self
                    .object(index, 0)
                    .and_then(|d| d.first().copied())
                    .unwrap_or(0);
                if current != 0 {
                    // Entries may only be written while the count is zero.
                    return Err(AbortCode::DEVICE_STATE);
                }
                let v = u32::from_le_bytes([data[0], data[1], data[2], data[3]]);
                let m = MappedObject::from_entry(v);
                let ok = self
                    .od
                    .get(&(m.index, m.subindex))
                    .is_some_and(|e| e.mappable && e.size == Some(usize::from(m.bits / 8)));
                if !ok {
                    return Err(AbortCode::NOT_MAPPABLE);
                }
            }
        }
        if is_pdo_comm && sub == 1 {
            let v = u32::from_le_bytes([data[0], data[1], data[2], data[3]]);
            let cur = self.u32_at(index, 1);
            if v & COB_INVALID == 0 && cur & COB_INVALID == 0 && v != cur {
                // Changing the COB-ID of a valid PDO is not allowed (invalidate first).
                return Err(AbortCode::INVALID_VALUE);
            }
        }
        if index == od::MODES_OF_OPERATION && data.first().map(|&b| b as i8) != Some(od::MODE_CST) {
            return Err(AbortCode::INVALID_VALUE);
        }
        if index == od::MAX_TORQUE && u16::from_le_bytes([data[0], data[1]]) > 3000 {
            return Err(AbortCode::VALUE_TOO_HIGH);
        }
        Ok(())
    }

    fn on_sdo(&mut self, d: &[u8], now: Instant) -> Vec<CanFrame> {
        if d.len() != 8 {
            return Vec::new();
        }
        let cmd = d[0];
        let ccs = cmd >> 5;
        let index = u16::from_le_bytes([d[1], d[2]]);
        let sub = d[3];
        match self.sdo_fault {
            SdoFault::Silent => return Vec::new(),
            SdoFault::BadCommand => return self.sdo_reply([0xE0, d[1], d[2], d[3], 0, 0, 0, 0]),
            SdoFault::AbortAll(code) if ccs != 4 => return self.sdo_abort(index, sub, code),
            _ => {}
        }
        match ccs {
            4 => {
                self.session = SdoSession::Idle;
                Vec::new()
            }
            1 => self.sdo_initiate_download(cmd, index, sub, d, now),
            0 => self.sdo_download_segment(cmd, d, now),
            2 => self.sdo_initiate_upload(index, sub),
            3 => self.sdo_upload_segment(cmd),
            _ => self.sdo_abort(index, sub, AbortCode::BAD_COMMAND),
        }
    }

    fn commit_write(&mut self, index: u16, sub: u8, data: &[u8], now: Instant) {
        self.write_object(index, sub, data);
        if index == od::PRODUCER_HEARTBEAT {
            self.schedule_heartbeat(now);
        }
    }

    fn sdo_initiate_download(
        &mut self,
        cmd: u8,
        index: u16,
        sub: u8,
        d: &[u8],
        now: Instant,
    ) -> Vec<CanFrame> {
        let expedited = cmd & 0x02 != 0;
        let size_given = cmd & 0x01 != 0;
        if expedited {
            let n = if size_given {
                4 - usize::from((cmd >> 2) & 3)
            } else {
                4
            };
            let mut data = d[4..4 + n].to_vec();
            // Without a size indication, take the object's own size.
            if !size_given && let Some(Some(sz)) = self.od.get(&(index, sub)).map(|e| e.size) {
                data.truncate(sz.min(4));
            }
            if let Err(code) = self.validate_write(index, sub, &data) {
                return self.sdo_abort(index, sub, code);
            }
            self.commit_write(index, sub, &data, now);
            self.session = SdoSession::Idle;
            return self.sdo_reply([0x60, d[1], d[2], d[3], 0, 0, 0, 0]);
        }
        let size = u32::from_le_bytes([d[4], d[5], d[6], d[7]]) as usize;
        if let Err(code) = self.check_access(index, sub, true) {
            return self.sdo_abort(index, sub, code);
        }
        if size > 64 {
            return self.sdo_abort(index, sub, AbortCode::LENGTH_TOO_HIGH);
        }
        self.session = SdoSession::Download {
            index,
            sub,
            size,
            data: Vec::new(),
            toggle: false,
        };
        self.sdo_reply([0x60, d[1], d[2], d[3], 0, 0, 0, 0])
    }

    fn sdo_download_segment(&mut self, cmd: u8, d: &[u8], now: Instant) -> Vec<CanFrame> {
        let SdoSession::Download {
            index,
            sub,
            size,
            mut data,
            toggle,
        } = std::mem::replace(&mut self.session, SdoSession::Idle)
        else {
            return self.sdo_abort(0, 0, AbortCode::BAD_COMMAND);
        };
        if (cmd & 0x10 != 0) != toggle {
            return self.sdo_abort(index, sub, AbortCode::TOGGLE_BIT);
        }
        let n = 7 - usize::from((cmd >> 1) & 7);
        data.extend_from_slice(&d[1..1 + n]);
        if data.len() > size {
            return self.sdo_abort(index, sub, AbortCode::LENGTH_TOO_HIGH);
        }
        let reply = [0x20 | (u8::from(toggle) << 4), 0, 0, 0, 0, 0, 0, 0];
        if cmd & 0x01 != 0 {
            if data.len() != size {
                return self.sdo_abort(index, sub, AbortCode::LENGTH_TOO_LOW);
            }
            if let Err(code) = self.validate_write(index, sub, &data) {
                return self.sdo_abort(index, sub, code);
            }
            self.commit_write(index, sub, &data, now);
        } else {
            self.session = SdoSession::Download {
                index,
                sub,
                size,
                data,
                toggle: !toggle,
            };
        }
        self.sdo_reply(reply)
    }

    fn sdo_initiate_upload(&mut self, index: u16, sub: u8) -> Vec<CanFrame> {
        if let Err(code) = self.check_access(index, sub, false) {
            return self.sdo_abort(index, sub, code);
        }
        let data = self.read_object(index, sub).unwrap_or_default();
        let [i0, i1] = index.to_le_bytes();
        if !data.is_empty() && data.len() <= 4 {
            let mut b = [
                0x43 | (((4 - data.len()) as u8) << 2),
                i0,
                i1,
                sub,
                0,
                0,
                0,
                0,
            ];
            b[4..4 + data.len()].copy_from_slice(&data);
            self.session = SdoSession::Idle;
            return self.sdo_reply(b);
        }
        let announced = if self.sdo_fault == SdoFault::ShortSize {
            data.len().saturating_sub(2)
        } else {
            data.len()
        };
        let s = (announced as u32).to_le_bytes();
        self.session = SdoSession::Upload {
            data,
            offset: 0,
            toggle: false,
        };
        self.sdo_reply([0x41, i0, i1, sub, s[0], s[1], s[2], s[3]])
    }

    fn sdo_upload_segment(&mut self, cmd: u8) -> Vec<CanFrame> {
        let SdoSession::Upload {
            data,
            offset,
            toggle,
        } = std::mem::replace(&mut self.session, SdoSession::Idle)
        else {
            return self.sdo_abort(0, 0, AbortCode::BAD_COMMAND);
        };
        if (cmd & 0x10 != 0) != toggle {
            return self.sdo_abort(0, 0, AbortCode::TOGGLE_BIT);
        }
        let chunk = &data[offset..(offset + 7).min(data.len())];
        let last = offset + chunk.len() >= data.len();
        let sent_toggle = if self.sdo_fault == SdoFault::WrongToggle {
            !toggle
        } else {
            toggle
        };
        let mut b = [
            (u8::from(sent_toggle) << 4) | (((7 - chunk.len()) as u8) << 1) | u8::from(last),
            0,
            0,
            0,
            0,
            0,
            0,
            0,
        ];
        b[1..1 + chunk.len()].copy_from_slice(chunk);
        let next = offset + chunk.len();
        if !last {
            self.session = SdoSession::Upload {
                data,
                offset: next,
                toggle: !toggle,
            };
        }
        self.sdo_reply(b)
    }
}

/// Decode a signed value of an object, for tests.
pub fn as_i32(data: &[u8]) -> i32 {
    let mut b = [0u8; 8];
    let n = data.len().min(8);
    b[..n].copy_from_slice(&data[..n]);
    sign_extend(u64::from_le_bytes(b), (n * 8) as u8) as i32
}

/// A mocked drive running on a transport in a background task.
pub struct MockDriveHandle {
    drive: Arc<Mutex<MockDrive>>,
    transport: Arc<dyn CanTransport>,
    task: tokio::task::JoinHandle<Result<(), CanError>>,
}

impl MockDriveHandle {
    /// Inspect or change the drive (do not block inside `f`).
    pub fn with<R>(&self, f: impl FnOnce(&mut MockDrive) -> R) -> R {
        f(&mut lock(&self.drive))
    }

    /// Inject a fault (EMCY + Fault state) and send the EMCY.
    pub async fn inject_fault(&self, code: u16) -> Result<(), CanError> {
        let frames = self.with(|d| d.inject_fault(code));
        self.transport.send_batch(&frames).await
    }

    /// A handle for stepping the plant from another task (real-time mode).
    pub fn plant(&self) -> MockPlant {
        MockPlant {
            drive: Arc::clone(&self.drive),
            transport: Arc::clone(&self.transport),
        }
    }

    /// Whether the background task has ended (link closed or failed).
    pub fn is_finished(&self) -> bool {
        self.task.is_finished()
    }

    /// Stop the background task.
    pub fn stop(self) {
        self.task.abort();
    }
}

/// A cloneable handle on a running mock drive for other tasks: steps its plant from outside (see
/// [`MockDrive::set_external_plant`]) and injects faults.
#[derive(Clone)]
pub struct MockPlant {
    drive: Arc<Mutex<MockDrive>>,
    transport: Arc<dyn CanTransport>,
}

impl MockPlant {
    /// Stop the drive's heartbeat.
    pub fn stop_heartbeat(&self) {
        lock(&self.drive).stop_heartbeat();
    }

    /// Inject a fault (EMCY + Fault state) and send the EMCY.
    pub async fn inject_fault(&self, code: u16) -> Result<(), CanError> {
        let frames = lock(&self.drive).inject_fault(code);
        self.transport.send_batch(&frames).await
    }

    /// Step the plant once; a failed step's EMCY is sent on the bus and `Ok(None)` returned.
    pub async fn step(&self) -> Result<Option<BenchSample>, CanError> {
        let r = lock(&self.drive).step_plant();
        match r {
            Ok(s) => Ok(Some(s)),
            Err(frames) => {
                self.transport.send_batch(&frames).await?;
                Ok(None)
            }
        }
    }
}

fn lock(d: &Mutex<MockDrive>) -> std::sync::MutexGuard<'_, MockDrive> {
    d.lock().unwrap_or_else(|p| p.into_inner())
}

/// Run `drive` on `transport`: boot (boot-up message), then answer frames and produce heartbeats
/// until the link closes.
pub fn spawn_mock_drive(transport: Arc<dyn CanTransport>, drive: MockDrive) -> MockDriveHandle {
    let drive = Arc::new(Mutex::new(drive));
    let (d, t) = (drive.clone(), transport.clone());
    let task = tokio::spawn(async move {
        let boot = lock(&d).boot(Instant::now());
        t.send_batch(&boot).await?;
        loop {
            let deadline = lock(&d).next_deadline();
            let sleep = async {
                match deadline {
                    Some(at) => tokio::time::sleep_until(at.into()).await,
                    None => std::future::pending::<()>().await,
                }
            };
            let out = tokio::select! {
                r = t.recv() => {
                    let f = r?;
                    lock(&d).on_frame(&f.frame, f.host_time)
                }
                () = sleep => lock(&d).poll(Instant::now()),
            };
            // A SYNC's TPDOs go out together (one write on SLCAN), as a drive sends them back to back.
            if !out.is_empty() {
                t.send_batch(&out).await?;
            }
        }
    });
    MockDriveHandle {
        drive,
        transport,
        task,
    }
}
