//! One robot's firmware: what a Khepera II with a K213 camera and a radio turret
//! answers to each command, against the simulated world.
//!
//! Every value the protocol notes tag **assumed** is a named constant here (or, for
//! the proximity model, in [`crate::proximity`]), so it can be corrected against a
//! real robot (docs/protocol.md gives each one's source). Position moves (`C`) follow
//! the `J` profile in the world's motor model; the boot banner and the text commands
//! are [`Firmware::reset`] and [`Firmware::text_command`]. Commands the world does not
//! model (PID settings, PWM, ADC, extension bus) are accepted and remembered but change
//! nothing: see [`Firmware::handle`].

use hal_sim::World;
use hal_sim::motor::Profile;
use khepera_protocol::boot::{BANNER_LINES, encode_lines};
use khepera_protocol::camera::{self, acquisition_period_ms};
use khepera_protocol::command::{DEFAULT_POSITION_PID, DEFAULT_PROFILE, DEFAULT_SPEED_PID};
use khepera_protocol::reply::SENSOR_COUNT;
use khepera_protocol::{
    ABSENT_TURRET_TEXT, AxisStatus, CameraCommand, CameraReply, Command, LedAction,
    PROTOCOL_ERROR_TEXT, ParseError, RADIO_DATA_LEN, RadioCommand, RadioReply, RadioStatus, Reply,
    SCAN_PIXELS, TextCommand, Version,
};
use tracker_core::robot::{EncoderCounts, WheelCommand};
use tracker_core::time::Span;

use crate::proximity::proximity;

/// The BIOS version `B` reports: `b,5.02,5.01` in K-Team's Khepera II FAQ.
pub const BIOS_VERSION: &str = "5.02";

/// The protocol version `B` reports.
pub const PROTOCOL_VERSION: &str = "5.01";

/// The radio turret's version and revision (`T,4,B`): `b,1,0` in KiKS (one source,
/// a simulator); the `t,4,` prefix it lacks there is assumed.
pub const RADIO_VERSION: (&str, &str) = ("1", "0");

/// What `process` prints: the lines of kMatlab's recorded session.
pub const PROCESS_LINES: [&str; 2] = [
    "Process N. 00000000  IDLE process for the micro-kernell, EF-98: Rev. 1.00",
    "Process N. 00000001  Start-up process of the Khepera, EF-98:    Rev. 5.00",
];

/// What `memory` prints: the lines of kMatlab's recorded session.
pub const MEMORY_LINES: [&str; 3] = [
    "First free ROM address:   16'00012490, used 57%",
    "First free RAM 1 address: 16'001243F4, used 13%",
    "First free RAM 2 address: 16'001A0000, used 0%",
];

/// Assumed: the K213 turret version `T,2,B` reports.
pub const CAMERA_VERSION: i32 = 1;

/// Assumed: the K213 turret revision `T,2,B` reports.
pub const CAMERA_REVISION: i32 = 0;

/// Assumed: what every ambient light sensor (`O`) reads: an evenly lit room (larger
/// is darker). The world has no light model.
pub const AMBIENT_LEVEL: u16 = 450;

/// Assumed: the K213's global light level (`T,2,L`, higher is darker). The world has
/// no light model.
pub const CAMERA_LIGHT_LEVEL: u16 = 300;

/// Assumed: the acquisition period id at power-on (200 ms by KiKS's table).
pub const DEFAULT_ACQUISITION_PERIOD_ID: u8 = 0;

/// Assumed: the sender an empty `T,4,R` reply names when nothing is waiting (it is
/// sent with length 0); 0 is the base station's id, never a robot's.
pub const NO_MESSAGE_SENDER: u8 = 0;

/// Assumed: what `I,0` to `I,2` read. RoadNarrows says the base uses channels 0-2 for
/// functions of its own (which is not stated), each a 10-bit reading of 0 to 4.096 V.
/// The world has no analogue inputs, so each reads a fixed level inside the range,
/// away from both rails, and a different one per channel so that a client that
/// mixes channels up shows it.
pub const BASE_ADC_VALUES: [i32; 3] = [620, 512, 410];

/// Assumed: what `I,3` to `I,5` read: those channels are on the General I/O turret
/// (RoadNarrows), which is not fitted.
pub const ADC_VALUE: i32 = 0;

/// What `k-team` prints: kMatlab's `kTeam` ("Display the list of members of the
/// K-Team") reads it as a multi-line answer. The real list is in no source; these
/// are the people the public sources name as K-Team's (the banner's ROM author,
/// kMatlab's two authors), one per line under a heading. No line holds a banner
/// marker, so a driver never takes the list for a reset.
pub const K_TEAM_LINES: [&str; 4] = [
    "Members of the K-Team:",
    "  Edoardo Franzi",
    "  Yves Piguet",
    "  Skye Legon",
];

/// Assumed: what an `R` (extension bus) read returns; the world has no bus.
pub const BUS_VALUE: i32 = 0;

/// The seconds between two camera acquisitions for a `U` id.
pub fn acquisition_period(id: u8) -> Option<Span> {
    acquisition_period_ms(id).map(|ms| Span::from_millis(i64::from(ms)))
}

/// The reply to a line that did not parse: an unknown command gets
/// [`Reply::CommandNotFound`], anything else (wrong arguments, a sub-command the
/// turret does not have) `z,Protocol error` as KiKS answers.
pub fn parse_error_reply(line: &[u8], error: &ParseError) -> Reply {
    let unknown_letter = line.first().is_some_and(|b| !b.is_ascii());
    match error {
        ParseError::UnknownCommand(_) => Reply::CommandNotFound,
        ParseError::NotAscii if unknown_letter => Reply::CommandNotFound,
        _ => Reply::Error(PROTOCOL_ERROR_TEXT.to_string()),
    }
}

/// The boot banner as the robot prints it at power-up and after a reset.
pub fn banner() -> Vec<u8> {
    encode_lines(&BANNER_LINES)
}

/// One robot's firmware state. The world holds the body (wheels, encoders), the
/// camera's view and the radio; this holds what the firmware itself remembers.
#[derive(Debug, Clone)]
pub struct Firmware {
    leds: [bool; 2],
    acquisition_period_id: u8,
    last_send_failed: bool,
    speed_pid: [i32; 3],
    position_pid: [i32; 3],
    profile: [i32; 4],
    position_target: Option<(i32, i32)>,
    pwm: Option<(i32, i32)>,
}

impl Default for Firmware {
    fn default() -> Self {
        let (speed, acc) = DEFAULT_PROFILE;
        Self {
            leds: [false; 2],
            acquisition_period_id: DEFAULT_ACQUISITION_PERIOD_ID,
            last_send_failed: false,
            speed_pid: DEFAULT_SPEED_PID,
            position_pid: DEFAULT_POSITION_PID,
            profile: [speed, acc, speed, acc],
            position_target: None,
            pwm: None,
        }
    }
}

impl Firmware {
    /// The firmware as it is at power-on.
    pub fn new() -> Self {
        Self::default()
    }

    /// LEDs 0 and 1, on or off.
    pub fn leds(&self) -> [bool; 2] {
        self.leds
    }

    /// The K213 acquisition period id last set with `U`.
    pub fn acquisition_period_id(&self) -> u8 {
        self.acquisition_period_id
    }

    /// Whether the last radio send failed (status bit 2).
    pub fn last_send_failed(&self) -> bool {
        self.last_send_failed
    }

    /// The speed PID (`A`): Kp, Ki, Kd.
    pub fn speed_pid(&self) -> [i32; 3] {
        self.speed_pid
    }

    /// The position PID (`F`): Kp, Ki, Kd.
    pub fn position_pid(&self) -> [i32; 3] {
        self.position_pid
    }

    /// The position move profile (`J`): max speed and acceleration, left then right.
    pub fn profile(&self) -> [i32; 4] {
        self.profile
    }

    /// The last position target (`C`).
    pub fn position_target(&self) -> Option<(i32, i32)> {
        self.position_target
    }

    /// The last PWM setting (`P`), which the world does not apply.
    pub fn pwm(&self) -> Option<(i32, i32)> {
        self.pwm
    }

    /// Parses one line and answers it: [`parse_error_reply`] if it does not parse.
    pub fn handle_line(&mut self, world: &mut World, index: usize, line: &[u8]) -> Reply {
        match Command::parse(line) {
            Ok(command) => self.handle(world, index, &command),
            Err(error) => parse_error_reply(line, &error),
        }
    }

    /// Powers the robot up: the firmware at its defaults, and the banner. The world's
    /// body is as the scenario built it (its counters at `world.encoder_start`).
    pub fn power_up(&mut self, world: &mut World, index: usize) -> Vec<u8> {
        *self = Firmware::default();
        world.set_camera_period(index, acquisition_period(self.acquisition_period_id));
        banner()
    }

    /// Resets the robot: as at power-up, and the wheels stop and the counters are
    /// zeroed. Returns the banner.
    pub fn reset(&mut self, world: &mut World, index: usize) -> Vec<u8> {
        world.set_command(index, tracker_core::robot::WheelCommand::STOP);
        world.set_encoders(index, EncoderCounts { left: 0, right: 0 });
        self.power_up(world, index)
    }

    /// Answers a text command with the lines the BIOS prints. `list` gets
    /// `Command not found`: its real output is in no public source (not even its
    /// shape, unlike `k-team`'s).
    pub fn text_command(
        &mut self,
        world: &mut World,
        index: usize,
        command: TextCommand,
    ) -> Vec<u8> {
        match command {
            TextCommand::Restart => self.reset(world, index),
            TextCommand::Process => encode_lines(&PROCESS_LINES),
            TextCommand::Memory => encode_lines(&MEMORY_LINES),
            TextCommand::List => Reply::CommandNotFound.encode(),
            TextCommand::KTeam => encode_lines(&K_TEAM_LINES),
        }
    }

    /// Answers one command for robot `index` of `world`.
    ///
    /// `C` moves the wheels along the `J` profile and `K` reports the move. Not
    /// simulated, only acknowledged and remembered: `A` and `F` (PIDs), `P` (PWM),
    /// `W` (bus write); `I` returns [`BASE_ADC_VALUES`] on the base's channels and
    /// [`ADC_VALUE`] on the others, `R` [`BUS_VALUE`].
    pub fn handle(&mut self, world: &mut World, index: usize, command: &Command) -> Reply {
        match command {
            Command::Versions => Reply::Versions {
                bios: version(BIOS_VERSION),
                protocol: version(PROTOCOL_VERSION),
            },
            Command::SetSpeed { left, right } => {
                // Past i16 saturates; the world then clamps to the firmware limit.
                world.set_command(
                    index,
                    WheelCommand {
                        left: saturate_i16(*left),
                        right: saturate_i16(*right),
                    },
                );
                Reply::Ack(b'd')
            }
            Command::ReadSpeed => {
                // The world's wheels follow the command (or the profile) exactly.
                let [left, right] = world.wheel_speeds(index).map(|v| v.round() as i32);
                Reply::Speed { left, right }
            }
            Command::SetPositionCounters { left, right } => {
                let counts = EncoderCounts {
                    left: *left,
                    right: *right,
                };
                world.set_encoders(index, counts);
                Reply::Ack(b'g')
            }
            Command::ReadPosition => {
                let EncoderCounts { left, right } = world.encoders(index);
                Reply::Position { left, right }
            }
            Command::MotionStatus => {
                // In speed mode both flags are 0 and the error 0, as in KiKS.
                let [left, right] = world.motion_status(index).map(|axis| AxisStatus {
                    on_target: axis.on_target,
                    position_mode: axis.position_mode,
                    error: axis.error_pulses.round() as i32,
                });
                Reply::MotionStatus { left, right }
            }
            Command::Led { led, action } => {
                if let Some(state) = self.leds.get_mut(usize::from(*led)) {
                    *state = match action {
                        LedAction::Off => false,
                        LedAction::On => true,
                        LedAction::Toggle => !*state,
                    };
                }
                Reply::Ack(b'l')
            }
            Command::ReadProximity => Reply::Proximity(proximity(world, index)),
            Command::ReadAmbient => Reply::Ambient([AMBIENT_LEVEL; SENSOR_COUNT]),
            Command::MoveTo { left, right } => {
                self.position_target = Some((*left, *right));
                let [speed_l, acc_l, speed_r, acc_r] = self.profile;
                let profiles = [
                    Profile::from_units(speed_l, acc_l),
                    Profile::from_units(speed_r, acc_r),
                ];
                world.move_to(index, [*left, *right], profiles);
                Reply::Ack(b'c')
            }
            Command::SetProfile {
                max_speed_left,
                acc_left,
                max_speed_right,
                acc_right,
            } => {
                self.profile = [*max_speed_left, *acc_left, *max_speed_right, *acc_right];
                Reply::Ack(b'j')
            }
            Command::SetSpeedPid { kp, ki, kd } => {
                self.speed_pid = [*kp, *ki, *kd];
                Reply::Ack(b'a')
            }
            Command::SetPositionPid { kp, ki, kd } => {
                self.position_pid = [*kp, *ki, *kd];
                Reply::Ack(b'f')
            }
            Command::SetPwm { left, right } => {
                self.pwm = Some((*left, *right));
                Reply::Ack(b'p')
            }
            Command::ReadAdc { channel } => Reply::Adc(
                BASE_ADC_VALUES
                    .get(usize::from(*channel))
                    .copied()
                    .unwrap_or(ADC_VALUE),
            ),
            Command::ReadBus { .. } => Reply::Bus(BUS_VALUE),
            Command::WriteBus { .. } => Reply::Ack(b'w'),
            Command::Camera(camera) => Reply::Camera(self.camera(world, index, *camera)),
            Command::Radio(radio) => Reply::Radio(self.radio(world, index, radio)),
            // No other turret is fitted.
            Command::Turret { .. } => Reply::Error(ABSENT_TURRET_TEXT.to_string()),
        }
    }

    fn camera(&mut self, world: &mut World, index: usize, command: CameraCommand) -> CameraReply {
        match command {
            CameraCommand::Version => CameraReply::Version {
                version: CAMERA_VERSION,
                revision: CAMERA_REVISION,
            },
            CameraCommand::LightLevel => CameraReply::LightLevel(CAMERA_LIGHT_LEVEL),
            CameraCommand::AcquisitionPeriod { id } => {
                self.acquisition_period_id = id;
                CameraReply::AcquisitionPeriodSet
            }
            CameraCommand::FullImage => CameraReply::FullImage(self.acquire(world, index)),
            CameraCommand::Image4Bit => {
                CameraReply::Image4Bit(camera::pack_4bit(&self.acquire(world, index)))
            }
            CameraCommand::Subsampled2 => {
                CameraReply::Subsampled2(camera::subsample2(&self.acquire(world, index)))
            }
            CameraCommand::Subsampled4 => {
                CameraReply::Subsampled4(camera::subsample4(&self.acquire(world, index)))
            }
            CameraCommand::Window8 { start } => CameraReply::Window8 {
                values: window(&self.acquire(world, index), start),
            },
            CameraCommand::Window16 { start } => CameraReply::Window16 {
                values: window(&self.acquire(world, index), start),
            },
            CameraCommand::BrightestPixel => {
                CameraReply::BrightestPixel(first_extreme(&self.acquire(world, index), |a, b| {
                    a > b
                }))
            }
            CameraCommand::DarkestPixel => {
                CameraReply::DarkestPixel(first_extreme(&self.acquire(world, index), |a, b| a < b))
            }
        }
    }

    /// The latest acquisition: the camera takes an image every acquisition period
    /// of world time, and a read returns the last one.
    fn acquire(&mut self, world: &mut World, index: usize) -> [u8; SCAN_PIXELS] {
        world.set_camera_period(index, acquisition_period(self.acquisition_period_id));
        world.latest_scan(index).0.0
    }

    fn radio(&mut self, world: &mut World, index: usize, command: &RadioCommand) -> RadioReply {
        match command {
            RadioCommand::Send { destination, data } => {
                // The message goes with its length: the receiver's `T,4,R` reports it
                // (KiKS's battle.m slices the data by it).
                let message = &data[..data.len().min(RADIO_DATA_LEN)];
                self.last_send_failed = !world.send_radio_message_to(index, *destination, message);
                RadioReply::Sent
            }
            RadioCommand::Status => RadioReply::Status(RadioStatus {
                ready_to_send: true,
                message_waiting: world.radio_waiting(index),
                last_send_failed: self.last_send_failed,
            }),
            RadioCommand::Version => RadioReply::Version {
                version: version(RADIO_VERSION.0),
                revision: version(RADIO_VERSION.1),
            },
            RadioCommand::Read => match world.receive_radio_message(index) {
                Some((packet, len)) => RadioReply::Received {
                    sender: packet.from,
                    data: packet.payload[..len].to_vec(),
                },
                None => RadioReply::Received {
                    sender: NO_MESSAGE_SENDER,
                    data: Vec::new(),
                },
            },
        }
    }
}

/// One of this module's version constants.
fn version(text: &str) -> Version {
    // The constants are versions; a typo shows up in the firmware tests.
    Version::parse(text).unwrap_or_else(|| Version::parse("0").expect("0 is a version"))
}

fn saturate_i16(value: i32) -> i16 {
    i16::try_from(value).unwrap_or(if value < 0 { i16::MIN } else { i16::MAX })
}

/// `N` pixels from `start`; the codec has checked that they fit.
fn window<const N: usize>(pixels: &[u8; SCAN_PIXELS], start: u8) -> [u8; N] {
    let start = usize::from(start);
    std::array::from_fn(|k| pixels.get(start + k).copied().unwrap_or(0))
}

/// The index of the first pixel that no later pixel beats under `better`.
fn first_extreme(pixels: &[u8; SCAN_PIXELS], better: impl Fn(u8, u8) -> bool) -> u8 {
    let mut best = 0usize;
    for (i, &value) in pixels.iter().enumerate() {
        if better(value, pixels[best]) {
            best = i;
        }
    }
    // 64 pixels: always fits.
    u8::try_from(best).unwrap_or(u8::MAX)
}

#[cfg(test)]
#[path = "firmware_tests.rs"]
mod tests;
