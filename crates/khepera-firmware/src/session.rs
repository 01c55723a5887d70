//! One robot's serial session as a byte stream: framing of the command lines, the
//! firmware's answers, and the faults injected on the way out.
//!
//! The session has no clock and no port: it turns bytes in into [`Output`]s, and the
//! caller (the emulator's robot thread, or a test) paces and delivers them.

use std::time::Duration;

use hal_sim::World;
use khepera_protocol::{Command, MAX_LINE_LEN, PROTOCOL_ERROR_TEXT, Reply, TextCommand};

use crate::faults::{Fault, FaultConfig, FaultInjector};
use crate::firmware::{Firmware, parse_error_reply};
use crate::quirks::Quirks;

/// What the session asks its port to do, in order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Output {
    /// Send these bytes.
    Bytes(Vec<u8>),
    /// Wait this long before the next output.
    Stall(Duration),
    /// Close the port: nothing more will be sent.
    Close,
}

/// Longest command line without its terminator: one terminator byte must still fit
/// within [`MAX_LINE_LEN`].
const MAX_COMMAND_CONTENT: usize = MAX_LINE_LEN - 1;

/// A line as it is being received.
#[derive(Debug, Clone, Default)]
enum Pending {
    #[default]
    Empty,
    Line(Vec<u8>),
    /// Past [`MAX_LINE_LEN`]: the rest is thrown away up to the next terminator.
    Overlong,
}

#[derive(Debug)]
pub struct Session {
    firmware: Firmware,
    faults: FaultInjector,
    pending: Pending,
    replies: u64,
    last_reply: Option<Reply>,
    closed: bool,
    quirks: Quirks,
}

impl Session {
    /// The session of robot `index` (which seeds its random faults).
    pub fn new(faults: FaultConfig, index: usize) -> Self {
        Self::with_quirks(faults, index, Quirks::default())
    }

    /// The session of a fake robot that answers with `quirks` (tests).
    pub fn with_quirks(faults: FaultConfig, index: usize, quirks: Quirks) -> Self {
        Self {
            firmware: Firmware::new(),
            faults: FaultInjector::new(faults, index as u64),
            pending: Pending::Empty,
            replies: 0,
            last_reply: None,
            closed: false,
            quirks,
        }
    }

    pub fn firmware(&self) -> &Firmware {
        &self.firmware
    }

    /// Replies produced so far (faulted ones included): the number the next one gets.
    pub fn replies(&self) -> u64 {
        self.replies
    }

    /// Whether the session has closed the port; it then ignores all input.
    pub fn is_closed(&self) -> bool {
        self.closed
    }

    /// Powers the robot up: the firmware at its defaults, and the boot banner to send.
    pub fn power_up(&mut self, world: &mut World, index: usize) -> Vec<Output> {
        let banner = self.firmware.power_up(world, index);
        vec![Output::Bytes(self.quirks.text(banner))]
    }

    /// Takes bytes from the port and answers every line they complete. A line ends at
    /// CR or LF; empty lines (as between the CR and LF of a CR LF) are ignored.
    pub fn receive(&mut self, bytes: &[u8], world: &mut World, index: usize) -> Vec<Output> {
        let mut out = Vec::new();
        for &byte in bytes {
            if self.closed {
                break;
            }
            if byte == b'\r' || byte == b'\n' {
                match std::mem::take(&mut self.pending) {
                    Pending::Empty => {}
                    Pending::Line(line) => self.answer(Some(&line), world, index, &mut out),
                    Pending::Overlong => self.answer(None, world, index, &mut out),
                }
                continue;
            }
            self.pending = match std::mem::take(&mut self.pending) {
                Pending::Empty => Pending::Line(vec![byte]),
                Pending::Line(line) if line.len() >= MAX_COMMAND_CONTENT => Pending::Overlong,
                Pending::Line(mut line) => {
                    line.push(byte);
                    Pending::Line(line)
                }
                Pending::Overlong => Pending::Overlong,
            };
        }
        out
    }

    /// Answers one line (`None`: an overlong one) and applies this reply's fault.
    fn answer(
        &mut self,
        line: Option<&[u8]>,
        world: &mut World,
        index: usize,
        out: &mut Vec<Output>,
    ) {
        let number = self.replies;
        self.replies += 1;
        let fault = self.faults.fault_for(number);
        if let Some(fault) = &fault {
            tracing::debug!(robot = index + 1, reply = number, ?fault, "fault injected");
        }
        if fault == Some(Fault::Close) {
            self.closed = true;
            out.push(Output::Close);
            return;
        }
        if fault == Some(Fault::Reset) {
            let banner = self.firmware.reset(world, index);
            out.push(Output::Bytes(self.quirks.text(banner)));
            return;
        }
        if let Some(text) = line.and_then(TextCommand::parse) {
            let bytes = self.firmware.text_command(world, index, text);
            out.push(Output::Bytes(self.quirks.text(bytes)));
            return;
        }
        let command = line.map(Command::parse);
        let reply = match (&fault, line, &command) {
            (Some(Fault::CommandNotFound), _, _) => Reply::CommandNotFound,
            (_, Some(_), Some(Ok(command))) => match self.quirks.answer_instead(command) {
                Some(reply) => reply,
                None => self.firmware.handle(world, index, command),
            },
            (_, Some(line), Some(Err(error))) => parse_error_reply(line, error),
            _ => Reply::Error(PROTOCOL_ERROR_TEXT.to_string()),
        };
        let reply = self.quirks.adjust(reply);
        let mut bytes = self.quirks.encode(&reply);
        match fault {
            None | Some(Fault::CommandNotFound) => out.push(Output::Bytes(bytes)),
            Some(Fault::Garble) => {
                self.faults.garble(&mut bytes);
                out.push(Output::Bytes(bytes));
            }
            Some(Fault::Drop) => {}
            Some(Fault::Stall(duration)) => {
                out.push(Output::Stall(duration));
                out.push(Output::Bytes(bytes));
            }
            Some(Fault::Partial) => {
                bytes.truncate(bytes.len() / 2);
                out.push(Output::Bytes(bytes));
            }
            Some(Fault::Interleave) => {
                let command = command.and_then(Result::ok);
                out.push(Output::Bytes(self.stale_line(command.as_ref())));
                out.push(Output::Bytes(bytes));
            }
            Some(Fault::Close | Fault::Reset) => {}
        }
        self.last_reply = Some(reply);
    }

    /// A well-formed line that does not answer `command`: the previous reply if it
    /// does not, else an acknowledgement of another command. A stale line that did
    /// answer it would be indistinguishable from the reply, on the wire as here.
    fn stale_line(&self, command: Option<&Command>) -> Vec<u8> {
        let answers = |reply: &Reply| command.is_some_and(|c| reply.answers(c));
        let previous = self.last_reply.clone().filter(|r| !answers(r));
        let fallback = [Reply::Ack(b'l'), Reply::Ack(b'g')]
            .into_iter()
            .find(|r| !answers(r));
        let stale = previous.or(fallback).unwrap_or(Reply::Ack(b'l'));
        self.quirks.encode(&stale)
    }
}

#[cfg(test)]
#[path = "session_tests.rs"]
mod tests;
