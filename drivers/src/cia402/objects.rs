//! Object dictionary indices of CiA 301 and CiA 402 used by the master.

/// Error register (CiA 301).
pub const ERROR_REGISTER: u16 = 0x1001;
/// Manufacturer device name (VISIBLE_STRING).
pub const DEVICE_NAME: u16 = 0x1008;
/// Producer heartbeat time in ms (UNSIGNED16).
pub const PRODUCER_HEARTBEAT: u16 = 0x1017;
/// Identity object: 1 vendor id, 2 product code, 3 revision, 4 serial number (UNSIGNED32).
pub const IDENTITY: u16 = 0x1018;
/// Last error code (UNSIGNED16).
pub const ERROR_CODE: u16 = 0x603F;
/// Controlword (UNSIGNED16).
pub const CONTROLWORD: u16 = 0x6040;
/// Statusword (UNSIGNED16).
pub const STATUSWORD: u16 = 0x6041;
/// Modes of operation (INTEGER8).
pub const MODES_OF_OPERATION: u16 = 0x6060;
/// Modes of operation display (INTEGER8).
pub const MODES_DISPLAY: u16 = 0x6061;
/// Position actual value, encoder counts (INTEGER32).
pub const POSITION_ACTUAL: u16 = 0x6064;
/// Velocity actual value (INTEGER32).
pub const VELOCITY_ACTUAL: u16 = 0x606C;
/// SI unit velocity (UNSIGNED32): exponent, numerator unit, denominator unit, reserved (high to low byte).
pub const SI_UNIT_VELOCITY: u16 = 0x60A9;
/// Position encoder resolution (factor group): 1 = encoder increments, 2 = motor revolutions (UNSIGNED32).
pub const ENCODER_RESOLUTION: u16 = 0x608F;
/// Gear ratio (factor group): 1 = motor revolutions, 2 = shaft revolutions (UNSIGNED32).
pub const GEAR_RATIO: u16 = 0x6091;
/// Target torque, per mille of rated torque (INTEGER16).
pub const TARGET_TORQUE: u16 = 0x6071;
/// Max torque, per mille of rated torque (UNSIGNED16).
pub const MAX_TORQUE: u16 = 0x6072;
/// Motor rated torque, mN·m (UNSIGNED32).
pub const RATED_TORQUE: u16 = 0x6076;
/// Torque actual value, per mille of rated torque (INTEGER16).
pub const TORQUE_ACTUAL: u16 = 0x6077;
/// Current actual value (INTEGER16; per mille of rated current in CiA 402, mA on EPOS-class drives).
pub const CURRENT_ACTUAL: u16 = 0x6078;

/// Mode of operation "cyclic synchronous torque".
pub const MODE_CST: i8 = 10;
