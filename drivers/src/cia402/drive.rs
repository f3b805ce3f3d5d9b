//! An async CiA 402 drive on the CANopen master: start-up (rated/max torque, CST mode, PDO mapping,
//! heartbeat, NMT start), the power state machine with the statusword checked at every step, the
//! non-blocking cyclic path ([`CyclicHandle`]) and a safe stop.

use std::time::{Duration, Instant};

use super::objects as od;
use super::scaling::TorqueScale;
use super::state::{Command, State, next_towards_enabled};
use crate::can::CanFrame;
use crate::canopen::NodeId;
use crate::canopen::master::{Master, MasterError};
use crate::canopen::nmt::NmtCommand;
use crate::canopen::pdo::{MappedObject, PdoKind, PdoMapping, sign_extend};
use crate::canopen::sync::SyncProducer;

/// Settings of a drive.
#[derive(Debug, Clone)]
pub struct DriveConfig {
    /// Node id.
    pub node: NodeId,
    /// Gear ratio (knee torque = ratio × motor torque).
    pub gear_ratio: f64,
    /// Largest commanded knee torque [N·m]; written to 0x6072 and clamped in software.
    pub max_knee_torque_nm: f64,
    /// Heartbeat period the drive is told to produce (0x1017) [ms].
    pub heartbeat_period_ms: u16,
    /// Heartbeat consumer timeout.
    pub heartbeat_timeout: Duration,
    /// Time allowed for each state-machine step.
    pub step_timeout: Duration,
    /// Statusword polling interval while waiting for a step.
    pub poll_interval: Duration,
    /// Deadline monitoring of RPDO1 by the drive itself (event timer 0x1400:05) [ms]; 0 = off. With
    /// it set, a drive that gets no set-point for this long faults and removes torque on its own,
    /// whatever happened to the host.
    pub rpdo_timeout_ms: u16,
}

impl DriveConfig {
    /// Defaults for node `node`: gear 51, 3 N·m, heartbeat 50 ms with 200 ms timeout, 1 s per step.
    pub fn new(node: NodeId) -> Self {
        Self {
            node,
            gear_ratio: 51.0,
            max_knee_torque_nm: 3.0,
            heartbeat_period_ms: 50,
            heartbeat_timeout: Duration::from_millis(200),
            step_timeout: Duration::from_secs(1),
            poll_interval: Duration::from_millis(5),
            rpdo_timeout_ms: 0,
        }
    }
}

/// Errors of the drive layer.
#[derive(Debug, thiserror::Error)]
pub enum DriveError {
    /// A CANopen operation failed.
    #[error("{context}: {cause}")]
    Master {
        /// What was being done.
        context: String,
        /// The failure.
        cause: MasterError,
    },
    /// A state-machine step did not reach its target in time.
    #[error(
        "drive {node}: {command} did not reach \"{expected}\" within {waited:?}; the drive is in \"{reached}\" (statusword {statusword:#06x})"
    )]
    TransitionTimeout {
        /// Node.
        node: u8,
        /// The command sent.
        command: Command,
        /// The state it should have reached.
        expected: State,
        /// The last state read.
        reached: State,
        /// The last statusword read.
        statusword: u16,
        /// How long the master waited.
        waited: Duration,
    },
    /// The drive went to Fault during a step.
    #[error(
        "drive {node} faulted during {command} (statusword {statusword:#06x}, error code 0x603F = {error_code})"
    )]
    Faulted {
        /// Node.
        node: u8,
        /// The command sent.
        command: Command,
        /// Statusword.
        statusword: u16,
        /// Last error code, or "unavailable".
        error_code: String,
    },
    /// The drive never reached Operation enabled.
    #[error(
        "drive {node} did not reach \"Operation enabled\" after {steps} steps; last statusword state \"{reached}\" ({statusword:#06x})"
    )]
    NotEnabled {
        /// Node.
        node: u8,
        /// Steps tried.
        steps: usize,
        /// Last state.
        reached: State,
        /// Last statusword.
        statusword: u16,
    },
    /// The command does not apply in the drive's present state.
    #[error(
        "drive {node}: {command} does not apply in state \"{state}\" (statusword {statusword:#06x})"
    )]
    NotApplicable {
        /// Node.
        node: u8,
        /// The command.
        command: Command,
        /// The present state.
        state: State,
        /// Statusword.
        statusword: u16,
    },
    /// The drive reports a rated torque of zero (0x6076), so torque cannot be scaled.
    #[error("drive {0} reports rated torque 0x6076 = 0: torque cannot be scaled")]
    NoRatedTorque(u8),
}

fn ctx(context: impl Into<String>) -> impl FnOnce(MasterError) -> DriveError {
    let context = context.into();
    move |cause| DriveError::Master { context, cause }
}

/// The identity object 0x1018.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Identity {
    /// Vendor id.
    pub vendor_id: u32,
    /// Product code.
    pub product_code: u32,
    /// Revision number.
    pub revision: u32,
    /// Serial number.
    pub serial: u32,
}

/// The standard PDO set: RPDO1 = controlword + target torque; TPDO1 = statusword + position actual;
/// TPDO2 = velocity actual + torque actual + current actual. All synchronous (every SYNC).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PdoSet {
    /// RPDO1 (master → drive).
    pub rpdo1: PdoMapping,
    /// TPDO1 (drive → master).
    pub tpdo1: PdoMapping,
    /// TPDO2 (drive → master).
    pub tpdo2: PdoMapping,
}

impl PdoSet {
    /// The standard set for `node`.
    pub fn standard(node: NodeId) -> Self {
        let m = MappedObject::new;
        let mk = |kind, n, objs| {
            PdoMapping::synchronous(kind, n, node, objs).unwrap_or_else(|_| PdoMapping {
                kind,
                number: n,
                cob_id: 0,
                transmission_type: 1,
                objects: Vec::new(),
            })
        };
        Self {
            rpdo1: mk(
                PdoKind::Receive,
                1,
                vec![m(od::CONTROLWORD, 0, 16), m(od::TARGET_TORQUE, 0, 16)],
            ),
            tpdo1: mk(
                PdoKind::Transmit,
                1,
                vec![m(od::STATUSWORD, 0, 16), m(od::POSITION_ACTUAL, 0, 32)],
            ),
            tpdo2: mk(
                PdoKind::Transmit,
                2,
                vec![
                    m(od::VELOCITY_ACTUAL, 0, 32),
                    m(od::TORQUE_ACTUAL, 0, 16),
                    m(od::CURRENT_ACTUAL, 0, 16),
                ],
            ),
        }
    }
}

/// Feedback decoded from the TPDOs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Feedback {
    /// Statusword.
    pub statusword: u16,
    /// Decoded state.
    pub state: State,
    /// Position actual 0x6064 [encoder counts].
    pub position_counts: i32,
    /// Velocity actual 0x606C [drive velocity units].
    pub velocity: i32,
    /// Torque actual 0x6077 [‰ of rated torque].
    pub torque_permille: i16,
    /// Torque actual as knee torque [N·m].
    pub torque_nm: f64,
    /// Current actual 0x6078 [drive current units].
    pub current: i16,
    /// Reception time of TPDO1.
    pub tpdo1_at: Instant,
    /// Reception time of TPDO2 (equal to `tpdo1_at` if TPDO2 was not yet received).
    pub tpdo2_at: Instant,
}

/// What start-up found.
#[derive(Debug, Clone)]
pub struct StartupReport {
    /// Rated torque 0x6076 [mN·m].
    pub rated_torque_mnm: u32,
    /// Max torque written to 0x6072 [‰].
    pub max_torque_permille: u16,
    /// The RPDO1 deadline the drive accepted (0x1400:05) [ms]; `None` if not configured or refused.
    pub rpdo_deadline_ms: Option<u16>,
}

/// A CiA 402 drive.
#[derive(Clone)]
pub struct Drive {
    master: Master,
    cfg: DriveConfig,
    pdos: PdoSet,
    scale: TorqueScale,
    max_permille: u16,
}

impl Drive {
    /// A drive on `master`. Torque scaling is set by [`Drive::start_up`].
    pub fn new(master: Master, cfg: DriveConfig) -> Self {
        let pdos = PdoSet::standard(cfg.node);
        let scale = TorqueScale {
            rated_motor_mnm: 0.0,
            gear_ratio: cfg.gear_ratio,
        };
        Self {
            master,
            cfg,
            pdos,
            scale,
            max_permille: 0,
        }
    }

    /// The master.
    pub fn master(&self) -> &Master {
        &self.master
    }

    /// The configuration.
    pub fn config(&self) -> &DriveConfig {
        &self.cfg
    }

    /// The PDO set used.
    pub fn pdos(&self) -> &PdoSet {
        &self.pdos
    }

    /// The torque scale (valid after start-up).
    pub fn scale(&self) -> TorqueScale {
        self.scale
    }

    fn node(&self) -> NodeId {
        self.cfg.node
    }

    /// Read the identity object 0x1018.
    pub async fn identity(&self) -> Result<Identity, DriveError> {
        let n = self.node();
        let m = &self.master;
        let r = |sub| async move {
            m.read_u32(n, od::IDENTITY, sub)
                .await
                .map_err(ctx(format!("reading identity 0x1018:{sub:02x}")))
        };
        Ok(Identity {
            vendor_id: r(1).await?,
            product_code: r(2).await?,
            revision: r(3).await?,
            serial: r(4).await?,
        })
    }

    /// Read the statusword by SDO.
    pub async fn statusword(&self) -> Result<u16, DriveError> {
        self.master
            .read_u16(self.node(), od::STATUSWORD, 0)
            .await
            .map_err(ctx("reading the statusword 0x6041"))
    }

    /// Write the controlword by SDO.
    pub async fn write_controlword(&self, cw: u16) -> Result<(), DriveError> {
        self.master
            .sdo_download(self.node(), od::CONTROLWORD, 0, &cw.to_le_bytes())
            .await
            .map_err(ctx(format!("writing controlword {cw:#06x}")))
    }

    async fn last_error_code(&self) -> String {
        match self.master.read_u16(self.node(), od::ERROR_CODE, 0).await {
            Ok(c) => format!(
                "{c:#06x} ({})",
                crate::canopen::emcy::describe_error_code(c)
            ),
            Err(_) => "unavailable".into(),
        }
    }

    /// Send one command and check the statusword until the state it should reach from the current
    /// state appears. Fails naming the reached state on timeout, or with the error code on a fault.
    pub async fn command(&self, cmd: Command) -> Result<State, DriveError> {
        let sw = self.statusword().await?;
        let from = State::from_statusword(sw);
        let Some(expected) = cmd.target(from) else {
            if from == State::Fault {
                return Err(DriveError::Faulted {
                    node: self.node().get(),
                    command: cmd,
                    statusword: sw,
                    error_code: self.last_error_code().await,
                });
            }
            return Err(DriveError::NotApplicable {
                node: self.node().get(),
                command: cmd,
                state: from,
                statusword: sw,
            });
        };
        if cmd == Command::FaultReset {
            // A rising edge of bit 7 is needed: clear it first.
            self.write_controlword(0).await?;
        }
        self.write_controlword(cmd.controlword()).await?;
        let start = Instant::now();
        loop {
            let sw = self.statusword().await?;
            let st = State::from_statusword(sw);
            if st == expected {
                return Ok(st);
            }
            if matches!(st, State::Fault | State::FaultReactionActive) && expected != State::Fault {
                return Err(DriveError::Faulted {
                    node: self.node().get(),
                    command: cmd,
                    statusword: sw,
                    error_code: self.last_error_code().await,
                });
            }
            let waited = start.elapsed();
            if waited >= self.cfg.step_timeout {
                return Err(DriveError::TransitionTimeout {
                    node: self.node().get(),
                    command: cmd,
                    expected,
                    reached: st,
                    statusword: sw,
                    waited,
                });
            }
            tokio::time::sleep(self.cfg.poll_interval).await;
        }
    }

    /// Walk the state machine to Operation enabled (fault reset first if needed).
    pub async fn enable_operation(&self) -> Result<(), DriveError> {
        const MAX_STEPS: usize = 8;
        let mut sw = self.statusword().await?;
        for step in 0..MAX_STEPS {
            let st = State::from_statusword(sw);
            if st == State::OperationEnabled {
                return Ok(());
            }
            match next_towards_enabled(st) {
                Some(cmd) => {
                    self.command(cmd).await?;
                }
                None => {
                    // Not ready / fault reaction: the drive moves on by itself; wait a step.
                    let start = Instant::now();
                    loop {
                        tokio::time::sleep(self.cfg.poll_interval).await;
                        sw = self.statusword().await?;
                        let now = State::from_statusword(sw);
                        if now != st {
                            break;
                        }
                        if start.elapsed() >= self.cfg.step_timeout {
                            return Err(DriveError::NotEnabled {
                                node: self.node().get(),
                                steps: step + 1,
                                reached: now,
                                statusword: sw,
                            });
                        }
                    }
                    continue;
                }
            }
            sw = self.statusword().await?;
        }
        Err(DriveError::NotEnabled {
            node: self.node().get(),
            steps: MAX_STEPS,
            reached: State::from_statusword(sw),
            statusword: sw,
        })
    }

    /// Bring the drive up for cyclic torque control, up to (not including) enabling operation:
    /// pre-operational, rated torque 0x6076, max torque 0x6072, mode 0x6060 = CST, PDO mapping,
    /// heartbeat producer 0x1017 and consumer, NMT start.
    pub async fn start_up(&mut self) -> Result<StartupReport, DriveError> {
        let n = self.node();
        let m = self.master.clone();
        m.nmt(NmtCommand::EnterPreOperational, Some(n))
            .await
            .map_err(ctx("sending NMT pre-operational"))?;
        let rated = m
            .read_u32(n, od::RATED_TORQUE, 0)
            .await
            .map_err(ctx("reading rated torque 0x6076"))?;
        if rated == 0 {
            return Err(DriveError::NoRatedTorque(n.get()));
        }
        self.scale = TorqueScale {
            rated_motor_mnm: f64::from(rated),
            gear_ratio: self.cfg.gear_ratio,
        };
        self.max_permille = self.scale.limit_permille(self.cfg.max_knee_torque_nm);
        m.sdo_download(n, od::MAX_TORQUE, 0, &self.max_permille.to_le_bytes())
            .await
            .map_err(ctx("writing max torque 0x6072"))?;
        m.sdo_download(n, od::MODES_OF_OPERATION, 0, &[od::MODE_CST as u8])
            .await
            .map_err(ctx(
                "writing modes of operation 0x6060 = 10 (cyclic synchronous torque)",
            ))?;
        for pdo in [&self.pdos.rpdo1, &self.pdos.tpdo1, &self.pdos.tpdo2] {
            m.configure_pdo(n, pdo).await.map_err(ctx("mapping PDOs"))?;
        }
        let mut rpdo_deadline_ms = None;
        if self.cfg.rpdo_timeout_ms > 0 {
            match m
                .sdo_download(n, 0x1400, 5, &self.cfg.rpdo_timeout_ms.to_le_bytes())
                .await
            {
                Ok(()) => rpdo_deadline_ms = Some(self.cfg.rpdo_timeout_ms),
                // A drive without deadline monitoring aborts the write: run without it (the host's
                // watchdogs remain), but say so.
                Err(MasterError::Sdo(crate::canopen::sdo::SdoError::Aborted { code, .. })) => {
                    tracing::warn!(
                        "drive {n} refuses the RPDO1 deadline 0x1400:05 ({code}): it will not stop \
                         the motor by itself if the host stops sending set-points"
                    );
                }
                Err(e) => {
                    return Err(ctx("writing the RPDO1 deadline (event timer 0x1400:05)")(e));
                }
            }
        }
        m.sdo_download(
            n,
            od::PRODUCER_HEARTBEAT,
            0,
            &self.cfg.heartbeat_period_ms.to_le_bytes(),
        )
        .await
        .map_err(ctx("writing producer heartbeat time 0x1017"))?;
        m.monitor_heartbeat(n, self.cfg.heartbeat_timeout);
        m.nmt(NmtCommand::Start, Some(n))
            .await
            .map_err(ctx("sending NMT start"))?;
        Ok(StartupReport {
            rated_torque_mnm: rated,
            max_torque_permille: self.max_permille,
            rpdo_deadline_ms,
        })
    }

    /// The non-blocking cyclic interface (valid after [`Drive::start_up`]).
    pub fn cyclic(&self) -> CyclicHandle {
        CyclicHandle {
            master: self.master.clone(),
            pdos: self.pdos.clone(),
            scale: self.scale,
            max_permille: self.max_permille,
            last_position: None,
        }
    }

    /// Stop safely: zero torque with quick stop in the RPDO, quick stop by SDO, then disable voltage.
    /// Best effort (each step is tried even if an earlier one failed); returns the final state if
    /// it could be read.
    pub async fn safe_stop(&self) -> Option<State> {
        let c = self.cyclic();
        let _ = c.send_rpdo(Command::QuickStop.controlword(), 0);
        let _ = self.master.try_send(SyncProducer::frame());
        if let Err(e) = self
            .write_controlword(Command::QuickStop.controlword())
            .await
        {
            tracing::warn!("quick stop by SDO failed: {e}");
        }
        let _ = c.send_rpdo(Command::DisableVoltage.controlword(), 0);
        if let Err(e) = self
            .write_controlword(Command::DisableVoltage.controlword())
            .await
        {
            tracing::warn!("disable voltage by SDO failed: {e}");
        }
        self.statusword().await.ok().map(State::from_statusword)
    }
}

/// Non-blocking access to the cyclic PDO exchange, for the control cycle.
#[derive(Clone)]
pub struct CyclicHandle {
    master: Master,
    pdos: PdoSet,
    scale: TorqueScale,
    max_permille: u16,
    last_position: Option<i32>,
}

impl CyclicHandle {
    /// The torque scale.
    pub fn scale(&self) -> TorqueScale {
        self.scale
    }

    /// Largest per-mille set-point sent.
    pub fn max_permille(&self) -> u16 {
        self.max_permille
    }

    /// Queue RPDO1 with a controlword and a per-mille torque (clamped to the max torque).
    pub fn send_rpdo(&self, controlword: u16, torque_permille: i16) -> Result<(), MasterError> {
        let f = self.rpdo_frame(controlword, torque_permille)?;
        self.master.try_send(f)
    }

    /// The RPDO1 frame for `controlword` and a knee torque in per mille of rated (clamped to the
    /// configured maximum), without sending it.
    pub fn rpdo_frame(
        &self,
        controlword: u16,
        torque_permille: i16,
    ) -> Result<CanFrame, MasterError> {
        let lim = self.max_permille.min(i16::MAX as u16) as i16;
        let t = torque_permille.clamp(-lim, lim);
        self.pdos
            .rpdo1
            .pack(&[u64::from(controlword), u64::from(t as u16)])
            .map_err(|e| MasterError::Stopped(e.to_string().into()))
    }

    /// One cycle: RPDO1 (enable operation, knee torque clamped) then SYNC. Returns the per-mille
    /// value sent. Never blocks.
    pub fn send_torque(&self, knee_nm: f64) -> Result<i16, MasterError> {
        let p = self.scale.knee_nm_to_permille(knee_nm, self.max_permille);
        self.send_rpdo(Command::EnableOperation.controlword(), p)?;
        self.master.try_send(SyncProducer::frame())?;
        Ok(p)
    }

    /// The newest feedback from TPDO1/TPDO2, if TPDO1 was received (non-blocking).
    pub fn feedback(&self) -> Option<Feedback> {
        let t1 = self.master.latest_pdo(self.pdos.tpdo1.cob_id)?;
        let v1 = self.pdos.tpdo1.unpack(t1.frame.data()).ok()?;
        let sw = v1[0] as u16;
        let mut fb = Feedback {
            statusword: sw,
            state: State::from_statusword(sw),
            position_counts: sign_extend(v1[1], 32) as i32,
            velocity: 0,
            torque_permille: 0,
            torque_nm: 0.0,
            current: 0,
            tpdo1_at: t1.host_time,
            tpdo2_at: t1.host_time,
        };
        if let Some(t2) = self.master.latest_pdo(self.pdos.tpdo2.cob_id)
            && let Ok(v2) = self.pdos.tpdo2.unpack(t2.frame.data())
        {
            fb.velocity = sign_extend(v2[0], 32) as i32;
            fb.torque_permille = sign_extend(v2[1], 16) as i16;
            fb.torque_nm = self.scale.permille_to_knee_nm(fb.torque_permille);
            fb.current = sign_extend(v2[2], 16) as i16;
            fb.tpdo2_at = t2.host_time;
        }
        Some(fb)
    }

    /// Wait (async) for a TPDO1 received after `after`; returns its feedback.
    pub async fn wait_feedback(&mut self, after: Instant, timeout: Duration) -> Option<Feedback> {
        self.master
            .wait_pdo(self.pdos.tpdo1.cob_id, after, timeout)
            .await?;
        let fb = self.feedback();
        self.last_position = fb.map(|f| f.position_counts);
        fb
    }
}
