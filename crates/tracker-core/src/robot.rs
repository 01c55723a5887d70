//! The hardware-abstraction trait every backend implements.
//!
//! Small and fallible in the embedded-hal manner: `&mut self` methods, raw readings in
//! the robot's own units, one error type per backend that maps onto a small shared
//! [`ErrorKind`] so generic code can decide what to do without knowing the backend.

use crate::radio::RADIO_PAYLOAD_LEN;

/// Number of pixels in a K213 linear camera scan.
pub const SCAN_PIXELS: usize = 64;

/// Raw encoder counters in pulses, as the robot reports them: 32-bit signed and
/// wrapping, so consumers difference them with wrapping arithmetic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EncoderCounts {
    pub left: i32,
    pub right: i32,
}

/// One 64-pixel grey scan, pixel 0 at the left of the view.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Scan(pub [u8; SCAN_PIXELS]);

/// Wheel speeds in Khepera units: pulses per 10 ms (8.33 mm/s each).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct WheelCommand {
    pub left: i16,
    pub right: i16,
}

impl WheelCommand {
    pub const STOP: WheelCommand = WheelCommand { left: 0, right: 0 };
}

/// A radio message as the radio turret delivers it: the sender's radio id and the
/// 16 data bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RadioPacket {
    pub from: u8,
    pub payload: [u8; RADIO_PAYLOAD_LEN],
}

/// What kind of failure a backend hit, independent of the backend.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    /// No (complete) answer in time.
    Timeout,
    /// The answer did not follow the protocol.
    Protocol,
    /// The link or the simulated world is gone.
    Disconnected,
    /// The caller asked for something the robot cannot do.
    InvalidArgument,
    /// Anything else.
    Other,
}

/// Implemented by each backend's error type.
pub trait Error: std::error::Error + Send + Sync + 'static {
    fn kind(&self) -> ErrorKind;
}

/// One Khepera II robot with a K213 camera and a radio turret.
pub trait Robot {
    type Error: Error;

    /// Reads the two wheel position counters.
    fn read_encoders(&mut self) -> Result<EncoderCounts, Self::Error>;

    /// Reads the latest camera acquisition.
    fn read_scan(&mut self) -> Result<Scan, Self::Error>;

    /// Sets the wheel speeds (pulses per 10 ms).
    fn set_wheel_speeds(&mut self, command: WheelCommand) -> Result<(), Self::Error>;

    /// Broadcasts one 16-byte radio message to the teammates.
    fn send_radio(&mut self, payload: &[u8; RADIO_PAYLOAD_LEN]) -> Result<(), Self::Error>;

    /// Takes the next received radio message, if any.
    fn receive_radio(&mut self) -> Result<Option<RadioPacket>, Self::Error>;

    /// Stops both wheels.
    fn stop(&mut self) -> Result<(), Self::Error> {
        self.set_wheel_speeds(WheelCommand::STOP)
    }
}
