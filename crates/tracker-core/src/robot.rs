//! The capabilities a backend implements: wheels, a linear camera, a team radio.
//!
//! Small and fallible in the embedded-hal manner: one trait per capability with
//! `&mut self` methods and raw readings in the robot's own units, an [`ErrorType`]
//! they share, and one error type per backend that maps onto a small shared
//! [`ErrorKind`] so generic code can decide what to do without knowing the backend.
//! Each backend implements the capabilities it has; [`Robot`] is any type with all
//! three.

use crate::radio::RADIO_PAYLOAD_LEN;
use crate::time::Span;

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
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[non_exhaustive]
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

/// The error type a backend's capabilities share (embedded-hal's `ErrorType`): a type
/// that has wheels and a camera fails in one way, whichever it was asked for.
pub trait ErrorType {
    type Error: Error;
}

impl<T: ErrorType + ?Sized> ErrorType for &mut T {
    type Error = T::Error;
}

/// Two wheels with position counters, driven by speed.
pub trait Wheels: ErrorType {
    /// Reads the two wheel position counters.
    fn read_encoders(&mut self) -> Result<EncoderCounts, Self::Error>;

    /// Sets the wheel speeds (pulses per 10 ms).
    fn set_wheel_speeds(&mut self, command: WheelCommand) -> Result<(), Self::Error>;

    /// Stops both wheels.
    fn stop(&mut self) -> Result<(), Self::Error> {
        self.set_wheel_speeds(WheelCommand::STOP)
    }
}

/// A 64-pixel linear camera (the K213).
pub trait LinearCamera: ErrorType {
    /// Reads the latest camera acquisition.
    fn read_scan(&mut self) -> Result<Scan, Self::Error>;

    /// How long before the last [`Self::read_scan`] returned its image was taken, if
    /// the camera can tell. A serial read whose first reply was lost holds the
    /// retry's image, taken up to seconds after the call began (a stall in between):
    /// the pose it was seen from is that time's. None: taken as the call began.
    fn last_scan_age(&self) -> Option<Span> {
        None
    }
}

/// The radio the team shares its 16-byte frames over.
pub trait TeamRadio: ErrorType {
    /// Sends one 16-byte message to every teammate.
    fn send_radio(&mut self, payload: &[u8; RADIO_PAYLOAD_LEN]) -> Result<(), Self::Error>;

    /// Takes the next received message, if any.
    fn receive_radio(&mut self) -> Result<Option<RadioPacket>, Self::Error>;
}

impl<T: Wheels + ?Sized> Wheels for &mut T {
    fn read_encoders(&mut self) -> Result<EncoderCounts, Self::Error> {
        T::read_encoders(self)
    }
    fn set_wheel_speeds(&mut self, command: WheelCommand) -> Result<(), Self::Error> {
        T::set_wheel_speeds(self, command)
    }
    fn stop(&mut self) -> Result<(), Self::Error> {
        T::stop(self)
    }
}

impl<T: LinearCamera + ?Sized> LinearCamera for &mut T {
    fn read_scan(&mut self) -> Result<Scan, Self::Error> {
        T::read_scan(self)
    }
    fn last_scan_age(&self) -> Option<Span> {
        T::last_scan_age(self)
    }
}

impl<T: TeamRadio + ?Sized> TeamRadio for &mut T {
    fn send_radio(&mut self, payload: &[u8; RADIO_PAYLOAD_LEN]) -> Result<(), Self::Error> {
        T::send_radio(self, payload)
    }
    fn receive_radio(&mut self) -> Result<Option<RadioPacket>, Self::Error> {
        T::receive_radio(self)
    }
}

/// What the tracker needs of a robot: wheels, a linear camera and a team radio. Any
/// type with the three capabilities is one; [`Assembled`] makes one from a body and a
/// radio of another kind.
pub trait Robot: Wheels + LinearCamera + TeamRadio {}

impl<T: Wheels + LinearCamera + TeamRadio + ?Sized> Robot for T {}

/// A robot whose wheels and camera are one backend's and whose radio is another's
/// (a Khepera on its serial cable, sharing frames over the network).
#[derive(Debug)]
pub struct Assembled<B, R> {
    pub body: B,
    pub radio: R,
}

/// The failure of one part of an [`Assembled`] robot.
#[derive(Debug, thiserror::Error)]
pub enum PartError<B: Error, R: Error> {
    #[error("{0}")]
    Body(#[source] B),
    #[error("radio: {0}")]
    Radio(#[source] R),
}

impl<B: Error, R: Error> Error for PartError<B, R> {
    fn kind(&self) -> ErrorKind {
        match self {
            PartError::Body(e) => e.kind(),
            PartError::Radio(e) => e.kind(),
        }
    }
}

impl<B: ErrorType, R: ErrorType> ErrorType for Assembled<B, R> {
    type Error = PartError<B::Error, R::Error>;
}

impl<B: Wheels, R: ErrorType> Wheels for Assembled<B, R> {
    fn read_encoders(&mut self) -> Result<EncoderCounts, Self::Error> {
        self.body.read_encoders().map_err(PartError::Body)
    }
    fn set_wheel_speeds(&mut self, command: WheelCommand) -> Result<(), Self::Error> {
        self.body.set_wheel_speeds(command).map_err(PartError::Body)
    }
    fn stop(&mut self) -> Result<(), Self::Error> {
        self.body.stop().map_err(PartError::Body)
    }
}

impl<B: LinearCamera, R: ErrorType> LinearCamera for Assembled<B, R> {
    fn read_scan(&mut self) -> Result<Scan, Self::Error> {
        self.body.read_scan().map_err(PartError::Body)
    }
    fn last_scan_age(&self) -> Option<Span> {
        self.body.last_scan_age()
    }
}

impl<B: ErrorType, R: TeamRadio> TeamRadio for Assembled<B, R> {
    fn send_radio(&mut self, payload: &[u8; RADIO_PAYLOAD_LEN]) -> Result<(), Self::Error> {
        self.radio.send_radio(payload).map_err(PartError::Radio)
    }
    fn receive_radio(&mut self) -> Result<Option<RadioPacket>, Self::Error> {
        self.radio.receive_radio().map_err(PartError::Radio)
    }
}
