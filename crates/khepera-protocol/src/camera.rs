//! The K213 linear vision turret (turret id [`CAMERA_TURRET_ID`](crate::CAMERA_TURRET_ID)): its sub-commands,
//! its replies and the image layouts they use.
//!
//! A command is `T,2,<sub-command>` and its reply `t,2,<sub-reply>`, the sub-reply
//! letter being the sub-command letter in lower case. Every read returns the latest
//! acquisition; pixel 0 is at the left of the view.

use std::ops::{Range, RangeInclusive};

use crate::line::{TurretLine, Writer};
use crate::{ParseError, SCAN_PIXELS};

/// Assumed: the start pixels an 8-pixel window (`Q,<start>`) accepts, 0-based, so
/// that the window fits in the scan.
pub const WINDOW8_START: RangeInclusive<u8> = 0..=56;

/// Assumed: the start pixels a 16-pixel window (`R,<start>`) accepts, 0-based, so
/// that the window fits in the scan.
pub const WINDOW16_START: RangeInclusive<u8> = 0..=48;

/// The wire value of pixel 0 in the brightest and darkest pixel replies (`o,<idx>`,
/// `p,<idx>`): the K213 numbers its pixels 0 to 63. [`CameraReply`] holds 0-based
/// indices whatever this is.
pub const EXTREME_PIXEL_INDEX_BASE: u8 = 0;

/// The acquisition period ids `U,<id>` accepts; see [`acquisition_period_ms`].
pub const ACQUISITION_PERIOD_IDS: RangeInclusive<u8> = 0..=7;

/// One source, itself a simulator (KiKS): the periods of ids 0 to 3, in milliseconds.
/// They are not in order; a real K213 may differ.
pub const SHORT_ACQUISITION_PERIODS_MS: [u32; 4] = [200, 50, 100, 150];

/// One source (KiKS, a simulator): the whole line KiKS answers to `T,2,U,<id>`, without
/// the `t,2,` every other turret reply has. [`crate::Reply::parse`] reads it as
/// [`CameraReply::AcquisitionPeriodSet`], which is encoded `t,2,u` (NIC's form).
pub const BARE_ACQUISITION_REPLY: &str = "u";

/// The acquisition period an id selects, in milliseconds: ids 4 to 7 are 250 ms,
/// 500 ms, 1 s and 5 s; ids 0 to 3 are [`SHORT_ACQUISITION_PERIODS_MS`].
pub fn acquisition_period_ms(id: u8) -> Option<u32> {
    match id {
        0..=3 => SHORT_ACQUISITION_PERIODS_MS.get(usize::from(id)).copied(),
        4 => Some(250),
        5 => Some(500),
        6 => Some(1000),
        7 => Some(5000),
        _ => None,
    }
}

/// Which pixels of the full scan one value of a sub-sampled image stands for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SubsampleLayout {
    /// Value `i` is pixel `factor * i`: the camera skips pixels.
    EveryNth,
    /// Value `i` is the mean (rounded down) of pixels `factor * i .. factor * (i + 1)`.
    GroupMean,
}

/// Assumed: how `S` (by 2) and `T` (by 4) sub-sample the scan. Value 0 always starts
/// at pixel 0; which layout the firmware uses is unknown.
pub const SUBSAMPLE_LAYOUT: SubsampleLayout = SubsampleLayout::EveryNth;

impl SubsampleLayout {
    /// The full-scan pixels that sub-sampled value `index` stands for.
    pub fn source_pixels(self, factor: usize, index: usize) -> Range<usize> {
        let start = factor * index;
        match self {
            SubsampleLayout::EveryNth => start..start + 1,
            SubsampleLayout::GroupMean => start..start + factor,
        }
    }
}

/// Sub-samples a scan by 2 as `S` does, following [`SUBSAMPLE_LAYOUT`].
pub fn subsample2(scan: &[u8; SCAN_PIXELS]) -> [u8; 32] {
    subsample(scan)
}

/// Sub-samples a scan by 4 as `T` does, following [`SUBSAMPLE_LAYOUT`].
pub fn subsample4(scan: &[u8; SCAN_PIXELS]) -> [u8; 16] {
    subsample(scan)
}

fn subsample<const N: usize>(scan: &[u8; SCAN_PIXELS]) -> [u8; N] {
    let factor = SCAN_PIXELS / N;
    let mut out = [0; N];
    for (i, value) in out.iter_mut().enumerate() {
        let pixels = scan
            .get(SUBSAMPLE_LAYOUT.source_pixels(factor, i))
            .unwrap_or(&[]);
        let sum: usize = pixels.iter().map(|&p| usize::from(p)).sum();
        *value = u8::try_from(sum / pixels.len().max(1)).unwrap_or(u8::MAX);
    }
    out
}

/// Scales a 4-bit value 0..=15 to a grey level (15 * 16 = 240), as pyrorobotics does
/// (one source): a 4-bit value is the grey level's high nibble.
pub const FOUR_BIT_SCALE: u8 = 16;

/// How the camera makes a 4-bit value from a grey level, `level >> 4`, the inverse
/// of [`FOUR_BIT_SCALE`]. Only [`pack_4bit`] (for the emulator) uses it.
pub const FOUR_BIT_SHIFT: u32 = 4;

/// Unpacks an `M` image: byte `i` holds pixel `2i` in its high nibble and pixel
/// `2i + 1` in its low nibble, each scaled by [`FOUR_BIT_SCALE`].
pub fn unpack_4bit(packed: &[u8; 32]) -> [u8; SCAN_PIXELS] {
    let mut scan = [0; SCAN_PIXELS];
    for (pair, &byte) in scan.chunks_exact_mut(2).zip(packed) {
        pair[0] = (byte >> 4) * FOUR_BIT_SCALE;
        pair[1] = (byte & 0x0f) * FOUR_BIT_SCALE;
    }
    scan
}

/// Packs a scan as `M` sends it, each pixel reduced by [`FOUR_BIT_SHIFT`]. For any
/// packed image, `pack_4bit(&unpack_4bit(&p)) == p`.
pub fn pack_4bit(scan: &[u8; SCAN_PIXELS]) -> [u8; 32] {
    let mut packed = [0; 32];
    for (byte, pair) in packed.iter_mut().zip(scan.chunks_exact(2)) {
        *byte = ((pair[0] >> FOUR_BIT_SHIFT) << 4) | (pair[1] >> FOUR_BIT_SHIFT);
    }
    packed
}

/// A K213 sub-command, sent as `T,2,<letter>[,<arg>]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CameraCommand {
    /// `B`: turret version.
    Version,
    /// `N`: the full 64-pixel image, 8 bits per pixel.
    FullImage,
    /// `M`: the full image at 4 bits per pixel, packed two pixels a byte.
    Image4Bit,
    /// `S`: the image sub-sampled by 2 (32 values).
    Subsampled2,
    /// `T`: the image sub-sampled by 4 (16 values).
    Subsampled4,
    /// `Q,<start>`: 8 pixels from `start`, in [`WINDOW8_START`].
    Window8 { start: u8 },
    /// `R,<start>`: 16 pixels from `start`, in [`WINDOW16_START`].
    Window16 { start: u8 },
    /// `O`: index of the brightest pixel.
    BrightestPixel,
    /// `P`: index of the darkest pixel.
    DarkestPixel,
    /// `L`: the global light level.
    LightLevel,
    /// `U,<id>`: set the acquisition period, `id` in [`ACQUISITION_PERIOD_IDS`].
    AcquisitionPeriod { id: u8 },
}

impl CameraCommand {
    /// The sub-command letter, upper case.
    pub fn letter(self) -> u8 {
        match self {
            CameraCommand::Version => b'B',
            CameraCommand::FullImage => b'N',
            CameraCommand::Image4Bit => b'M',
            CameraCommand::Subsampled2 => b'S',
            CameraCommand::Subsampled4 => b'T',
            CameraCommand::Window8 { .. } => b'Q',
            CameraCommand::Window16 { .. } => b'R',
            CameraCommand::BrightestPixel => b'O',
            CameraCommand::DarkestPixel => b'P',
            CameraCommand::LightLevel => b'L',
            CameraCommand::AcquisitionPeriod { .. } => b'U',
        }
    }

    /// Appends `,<letter>[,<arg>]` to a `T,2` line.
    pub(crate) fn write(self, line: Writer) -> Writer {
        let line = line.field(char::from(self.letter()));
        match self {
            CameraCommand::Window8 { start } | CameraCommand::Window16 { start } => {
                line.field(start)
            }
            CameraCommand::AcquisitionPeriod { id } => line.field(id),
            _ => line,
        }
    }

    /// Parses the text after `T,2,`.
    pub(crate) fn parse(turret: &TurretLine<'_>) -> Result<Self, ParseError> {
        let fields = || turret.sub_fields();
        let none = |command, what| fields()?.count(0, what).map(|()| command);
        match turret.sub_letter() {
            Some(b'B') => none(CameraCommand::Version, "camera B"),
            Some(b'N') => none(CameraCommand::FullImage, "camera N"),
            Some(b'M') => none(CameraCommand::Image4Bit, "camera M"),
            Some(b'S') => none(CameraCommand::Subsampled2, "camera S"),
            Some(b'T') => none(CameraCommand::Subsampled4, "camera T"),
            Some(b'Q') => Ok(CameraCommand::Window8 {
                start: fields()?.one(WINDOW8_START, "camera Q window start")?,
            }),
            Some(b'R') => Ok(CameraCommand::Window16 {
                start: fields()?.one(WINDOW16_START, "camera R window start")?,
            }),
            Some(b'O') => none(CameraCommand::BrightestPixel, "camera O"),
            Some(b'P') => none(CameraCommand::DarkestPixel, "camera P"),
            Some(b'L') => none(CameraCommand::LightLevel, "camera L"),
            Some(b'U') => Ok(CameraCommand::AcquisitionPeriod {
                id: fields()?.one(ACQUISITION_PERIOD_IDS, "camera U period id")?,
            }),
            _ => Err(turret.unknown()),
        }
    }
}

/// A K213 reply, received as `t,2,<letter>[,<value>]*`. Grey levels are 0..=255.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CameraReply {
    /// `b,<ver>,<rev>`.
    Version { version: i32, revision: i32 },
    /// `n,` then 64 grey levels, pixel 0 first.
    FullImage([u8; SCAN_PIXELS]),
    /// `m,` then 32 packed bytes as sent; see [`unpack_4bit`].
    Image4Bit([u8; 32]),
    /// `s,` then 32 values; see [`SUBSAMPLE_LAYOUT`].
    Subsampled2([u8; 32]),
    /// `t,` then 16 values; see [`SUBSAMPLE_LAYOUT`].
    Subsampled4([u8; 16]),
    /// `q,` then 8 grey levels (the start is not echoed).
    Window8 { values: [u8; 8] },
    /// `r,` then 16 grey levels (the start is not echoed).
    Window16 { values: [u8; 16] },
    /// `o,<idx>`: the 0-based index of the brightest pixel, 0..=63 (sent with
    /// [`EXTREME_PIXEL_INDEX_BASE`] added).
    BrightestPixel(u8),
    /// `p,<idx>`: the 0-based index of the darkest pixel, as for `BrightestPixel`.
    DarkestPixel(u8),
    /// `l,<msb>,<lsb>`: the global light level msb * 256 + lsb, higher is darker.
    LightLevel(u16),
    /// `u`: the acquisition period was set.
    AcquisitionPeriodSet,
}

/// Grey levels and packed bytes.
const BYTE: RangeInclusive<u8> = 0..=u8::MAX;

/// The wire values of the brightest and darkest pixel indices.
const EXTREME_INDEX: RangeInclusive<i32> =
    EXTREME_PIXEL_INDEX_BASE as i32..=EXTREME_PIXEL_INDEX_BASE as i32 + SCAN_PIXELS as i32 - 1;

impl CameraReply {
    /// The sub-reply letter, lower case.
    pub fn letter(&self) -> u8 {
        match self {
            CameraReply::Version { .. } => b'b',
            CameraReply::FullImage(_) => b'n',
            CameraReply::Image4Bit(_) => b'm',
            CameraReply::Subsampled2(_) => b's',
            CameraReply::Subsampled4(_) => b't',
            CameraReply::Window8 { .. } => b'q',
            CameraReply::Window16 { .. } => b'r',
            CameraReply::BrightestPixel(_) => b'o',
            CameraReply::DarkestPixel(_) => b'p',
            CameraReply::LightLevel(_) => b'l',
            CameraReply::AcquisitionPeriodSet => b'u',
        }
    }

    /// Appends `,<letter>[,<value>]*` to a `t,2` line.
    pub(crate) fn write(&self, line: Writer) -> Writer {
        let line = line.field(char::from(self.letter()));
        match self {
            CameraReply::Version { version, revision } => line.field(version).field(revision),
            CameraReply::FullImage(values) => line.fields(values),
            CameraReply::Image4Bit(values) | CameraReply::Subsampled2(values) => {
                line.fields(values)
            }
            CameraReply::Subsampled4(values) | CameraReply::Window16 { values } => {
                line.fields(values)
            }
            CameraReply::Window8 { values } => line.fields(values),
            CameraReply::BrightestPixel(index) | CameraReply::DarkestPixel(index) => {
                line.field(i32::from(*index) + i32::from(EXTREME_PIXEL_INDEX_BASE))
            }
            CameraReply::LightLevel(level) => line.field(level >> 8).field(level & 0xff),
            CameraReply::AcquisitionPeriodSet => line,
        }
    }

    /// Parses the text after `t,2,`.
    pub(crate) fn parse(turret: &TurretLine<'_>) -> Result<Self, ParseError> {
        let fields = || turret.sub_fields();
        // N values in 0..=255.
        fn bytes<const N: usize>(
            turret: &TurretLine<'_>,
            what: &'static str,
        ) -> Result<[u8; N], ParseError> {
            let fields = turret.sub_fields()?;
            fields.count(N, what)?;
            fields.array(0, BYTE, what)
        }
        let extreme = |what| {
            let wire = fields()?.one(EXTREME_INDEX, what)?;
            let index = wire - i32::from(EXTREME_PIXEL_INDEX_BASE);
            // In 0..=63 by the range above.
            Ok(u8::try_from(index).unwrap_or(u8::MAX))
        };
        match turret.sub_letter() {
            Some(b'b') => {
                let [version, revision] = fields()?.ints("camera b reply")?;
                Ok(CameraReply::Version { version, revision })
            }
            Some(b'n') => Ok(CameraReply::FullImage(bytes(turret, "camera n pixel")?)),
            Some(b'm') => Ok(CameraReply::Image4Bit(bytes(
                turret,
                "camera m packed byte",
            )?)),
            Some(b's') => Ok(CameraReply::Subsampled2(bytes(turret, "camera s value")?)),
            Some(b't') => Ok(CameraReply::Subsampled4(bytes(turret, "camera t value")?)),
            Some(b'q') => Ok(CameraReply::Window8 {
                values: bytes(turret, "camera q pixel")?,
            }),
            Some(b'r') => Ok(CameraReply::Window16 {
                values: bytes(turret, "camera r pixel")?,
            }),
            Some(b'o') => Ok(CameraReply::BrightestPixel(extreme(
                "camera o pixel index",
            )?)),
            Some(b'p') => Ok(CameraReply::DarkestPixel(extreme("camera p pixel index")?)),
            Some(b'l') => {
                let [msb, lsb]: [u8; 2] = bytes(turret, "camera l light level byte")?;
                Ok(CameraReply::LightLevel(u16::from_be_bytes([msb, lsb])))
            }
            Some(b'u') => fields()?
                .count(0, "camera u reply")
                .map(|()| CameraReply::AcquisitionPeriodSet),
            _ => Err(turret.unknown()),
        }
    }
}

/// How a driver reads the camera: the image commands, from the most to the least
/// bytes on the wire. At 9600 baud a full
/// image alone takes about 0.3 s.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum CameraRead {
    /// `N`: 64 values, about 260 characters.
    #[default]
    Full,
    /// `M`: 64 pixels at 4 bits, 32 values.
    FourBit,
    /// `S`: every second pixel, 32 values.
    Subsampled2,
    /// `T`: every fourth pixel, 16 values.
    Subsampled4,
    /// `O`, the index of the brightest pixel, then `R`, the 16 pixels around it: the
    /// blob's centroid and its contrast against the background beside it, so a lost
    /// target shows as a flat window (the index alone always names some pixel, and
    /// the light level `L` is the whole image's). About 100 characters in two
    /// commands.
    Brightest,
}

impl CameraRead {
    /// Every read mode.
    pub const ALL: [CameraRead; 5] = [
        CameraRead::Full,
        CameraRead::FourBit,
        CameraRead::Subsampled2,
        CameraRead::Subsampled4,
        CameraRead::Brightest,
    ];

    /// Its name in a team file (`[link] camera_read`).
    pub fn name(self) -> &'static str {
        match self {
            CameraRead::Full => "full",
            CameraRead::FourBit => "four_bit",
            CameraRead::Subsampled2 => "subsampled2",
            CameraRead::Subsampled4 => "subsampled4",
            CameraRead::Brightest => "brightest",
        }
    }

    pub fn command(self) -> CameraCommand {
        match self {
            CameraRead::Full => CameraCommand::FullImage,
            CameraRead::FourBit => CameraCommand::Image4Bit,
            CameraRead::Subsampled2 => CameraCommand::Subsampled2,
            CameraRead::Subsampled4 => CameraCommand::Subsampled4,
            CameraRead::Brightest => CameraCommand::BrightestPixel,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_read_s_name_is_its_team_file_spelling() {
        for read in CameraRead::ALL {
            let quoted = format!("\"{}\"", read.name());
            assert_eq!(serde_json::to_string(&read).ok(), Some(quoted));
        }
    }

    #[test]
    fn unpack_scales_nibbles_high_first() {
        let mut packed = [0u8; 32];
        packed[0] = 0xf0;
        packed[31] = 0x1e;
        let scan = unpack_4bit(&packed);
        assert_eq!(&scan[..2], &[240, 0]);
        assert_eq!(&scan[62..], &[16, 14 * 16]);
        assert_eq!(pack_4bit(&scan), packed);
    }

    #[test]
    fn pack_keeps_the_high_bits() {
        let mut scan = [0u8; SCAN_PIXELS];
        scan[0] = 0x9c;
        scan[1] = 0x0f;
        scan[2] = 0xff;
        let packed = pack_4bit(&scan);
        assert_eq!(&packed[..2], &[0x90, 0xf0]);
    }

    #[test]
    fn subsampling_follows_the_layout() {
        let scan: [u8; SCAN_PIXELS] = std::array::from_fn(|i| i as u8 * 4);
        let by2 = subsample2(&scan);
        let by4 = subsample4(&scan);
        match SUBSAMPLE_LAYOUT {
            SubsampleLayout::EveryNth => {
                assert_eq!((by2[0], by2[1], by2[31]), (0, 8, 248));
                assert_eq!((by4[0], by4[1], by4[15]), (0, 16, 240));
            }
            SubsampleLayout::GroupMean => {
                assert_eq!((by2[0], by2[1], by2[31]), (2, 10, 250));
                assert_eq!((by4[0], by4[1], by4[15]), (6, 22, 246));
            }
        }
        assert_eq!(SubsampleLayout::GroupMean.source_pixels(4, 2), 8..12);
        assert_eq!(SubsampleLayout::EveryNth.source_pixels(2, 3), 6..7);
    }

    #[test]
    fn known_acquisition_periods() {
        assert_eq!(acquisition_period_ms(4), Some(250));
        assert_eq!(acquisition_period_ms(7), Some(5000));
        assert_eq!(acquisition_period_ms(0), Some(200));
        assert_eq!(acquisition_period_ms(1), Some(50));
        assert_eq!(acquisition_period_ms(3), Some(150));
        assert_eq!(acquisition_period_ms(8), None);
        assert!(ACQUISITION_PERIOD_IDS.contains(&7));
    }

    #[test]
    fn windows_fit_in_the_scan() {
        assert!(usize::from(*WINDOW8_START.end()) + 8 <= SCAN_PIXELS);
        assert!(usize::from(*WINDOW16_START.end()) + 16 <= SCAN_PIXELS);
    }
}
