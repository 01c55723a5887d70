//! What the BIOS prints at power-up or reset, and the few text commands it takes
//! besides the one-letter protocol (docs/protocol.md, "Text commands and boot").
//!
//! The banner comes at power-up and after a reset, never because a port was opened:
//! a driver can meet it before its first command and, if the robot resets, in the
//! middle of a run. Its lines are not replies, so they are recognised here rather
//! than given to [`Reply::parse`](crate::Reply::parse).

/// The banner lines, in order, as the emulator prints them: the text of K-Team's
/// Khepera II FAQ (one source). Assumed: the split into these two lines (the FAQ's
/// other rendering runs them into one) and their CR LF endings.
pub const BANNER_LINES: [&str; 2] = [
    "ROM of minirobot KHEPERA, Edoardo Franzi K-Team S.A. October 22, 1998 Rev. 5.01",
    "Serial Communication Protocol",
];

/// The same banner with the FAQ's first line split in three (a flattened line break
/// may hide behind the comma after KHEPERA): the other shape a robot may print. No
/// source shows it; the driver must recognise it all the same.
pub const FOUR_LINE_BANNER_LINES: [&str; 4] = [
    "ROM of minirobot KHEPERA",
    "Edoardo Franzi K-Team S.A.",
    "October 22, 1998 Rev. 5.01",
    "Serial Communication Protocol",
];

/// Month names a banner's date line starts with ("October 22, 1998 Rev. 5.01").
const MONTHS: [&str; 12] = [
    "January",
    "February",
    "March",
    "April",
    "May",
    "June",
    "July",
    "August",
    "September",
    "October",
    "November",
    "December",
];

/// The banner's first words, which iqr waits for after `restart`.
pub const BANNER_START: &str = "ROM of minirobot";

/// Texts that mark a banner line wherever they stand in it: leading spaces, another
/// date or revision do not hide a line from [`is_banner_line`]. None of them is in the
/// output of `process` or `memory`.
const BANNER_MARKERS: [&str; 3] = [BANNER_START, "K-Team S.A.", "Serial Communication Protocol"];

/// Whether a line (without its terminator) is part of the boot banner. No reply of
/// the protocol contains any of the markers: replies are a lower-case letter and
/// comma-separated numbers, or one of the two error lines.
pub fn is_banner_line(line: &[u8]) -> bool {
    let Ok(text) = std::str::from_utf8(line) else {
        return false;
    };
    BANNER_MARKERS.iter().any(|marker| text.contains(marker)) || is_date_line(text)
}

/// A banner's date and revision standing on a line of their own: a month name first
/// and `Rev.` after it. `process` lines carry `Rev.` too, but start with `Process`.
fn is_date_line(text: &str) -> bool {
    let text = text.trim_start();
    MONTHS.iter().any(|month| text.starts_with(month)) && text.contains("Rev.")
}

/// Whether a line is the banner's first line: the robot has just reset.
pub fn is_banner_start(line: &[u8]) -> bool {
    std::str::from_utf8(line).is_ok_and(|text| text.contains(BANNER_START))
}

/// Lines of text as the robot prints them, each ended by CR LF.
pub fn encode_lines(lines: &[&str]) -> Vec<u8> {
    let mut bytes = Vec::new();
    for line in lines {
        bytes.extend_from_slice(line.as_bytes());
        bytes.extend_from_slice(crate::REPLY_TERMINATOR);
    }
    bytes
}

/// The text commands the BIOS takes, sent as a lower-case word and a terminator.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TextCommand {
    /// `restart`: resets the robot, which then prints the banner (iqr waits for it).
    Restart,
    /// `process`: used in kMatlab's recorded sessions.
    Process,
    /// `memory`: used in kMatlab's recorded sessions.
    Memory,
    /// `list`: used in kMatlab's recorded sessions.
    List,
    /// `k-team`: kMatlab's `kTeam` sends it and shows the answer, a list of the
    /// members of K-Team, several lines.
    KTeam,
}

impl TextCommand {
    /// The word sent.
    pub fn word(self) -> &'static str {
        match self {
            TextCommand::Restart => "restart",
            TextCommand::Process => "process",
            TextCommand::Memory => "memory",
            TextCommand::List => "list",
            TextCommand::KTeam => "k-team",
        }
    }

    /// The bytes to send, terminator included.
    pub fn encode(self) -> Vec<u8> {
        let mut bytes = self.word().as_bytes().to_vec();
        bytes.push(crate::TERMINATOR);
        bytes
    }

    /// The text command a line (terminator optional) is, if it is one.
    pub fn parse(line: &[u8]) -> Option<TextCommand> {
        let body = line
            .strip_suffix(b"\r\n")
            .or_else(|| line.strip_suffix(b"\n"))
            .or_else(|| line.strip_suffix(b"\r"))
            .unwrap_or(line);
        [
            TextCommand::Restart,
            TextCommand::Process,
            TextCommand::Memory,
            TextCommand::List,
            TextCommand::KTeam,
        ]
        .into_iter()
        .find(|command| command.word().as_bytes() == body)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Reply;

    #[test]
    fn every_banner_line_is_recognised_and_none_parses_as_a_reply() {
        for line in BANNER_LINES {
            assert!(is_banner_line(line.as_bytes()), "{line}");
            assert!(Reply::parse(line.as_bytes()).is_err(), "{line}");
        }
        assert!(is_banner_start(BANNER_LINES[0].as_bytes()));
        assert!(!is_banner_start(BANNER_LINES[1].as_bytes()));
        // The split the issue's summary gave, and leading spaces.
        for line in [" ROM of minirobot KHEPERA ", "Edoardo Franzi K-Team S.A."] {
            assert!(is_banner_line(line.as_bytes()), "{line}");
        }
        assert_eq!(
            encode_lines(&BANNER_LINES),
            format!("{}\r\n{}\r\n", BANNER_LINES[0], BANNER_LINES[1]).into_bytes()
        );
    }

    #[test]
    fn every_line_of_the_four_line_banner_is_recognised() {
        for line in FOUR_LINE_BANNER_LINES {
            assert!(is_banner_line(line.as_bytes()), "{line}");
            assert!(Reply::parse(line.as_bytes()).is_err(), "{line}");
        }
        assert!(is_banner_start(FOUR_LINE_BANNER_LINES[0].as_bytes()));
        // The date line alone, with another date.
        assert!(is_banner_line(b" March 3, 2002 Rev. 5.02"));
        // `process` output mentions a revision but is no banner.
        let process = "Process N. 00000000  IDLE process for the micro-kernell, EF-98: Rev. 1.00";
        assert!(!is_banner_line(process.as_bytes()));
        assert!(!is_banner_line(b"May the robot answer"));
    }

    #[test]
    fn replies_are_not_banner_lines() {
        for line in [
            "b,5.02,5.01",
            "Command not found",
            "z,Protocol error",
            "t,2,n,1,2",
        ] {
            assert!(!is_banner_line(line.as_bytes()), "{line}");
        }
    }

    #[test]
    fn text_commands_round_trip_and_letters_are_not_text_commands() {
        for command in [
            TextCommand::Restart,
            TextCommand::Process,
            TextCommand::Memory,
            TextCommand::List,
            TextCommand::KTeam,
        ] {
            assert_eq!(TextCommand::parse(&command.encode()), Some(command));
        }
        assert_eq!(
            TextCommand::parse(b"restart\r\n"),
            Some(TextCommand::Restart)
        );
        assert_eq!(TextCommand::parse(b"B\n"), None);
        assert_eq!(TextCommand::parse(b"restarts"), None);
    }
}
