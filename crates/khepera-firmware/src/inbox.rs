//! The robot's end of an in-memory line on a simulated clock: a session's replies,
//! each readable from the time the emulated wire would have delivered it. The
//! driver's tests and the rehearsal (`tracker-app rehearse`) drive the firmware
//! through it without pseudo-terminals and without sleeping.

use std::collections::VecDeque;
use std::time::Duration;

use crate::session::Output;

/// Replies queued by when they become readable, in order: a wire delivers in order.
#[derive(Debug, Default)]
pub struct TimedInbox {
    queue: VecDeque<(Duration, Vec<u8>)>,
    /// When the wire back is free: each reply follows the one before.
    free_at: Duration,
}

/// The port was closed by fault injection ([`Output::Close`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Closed;

impl TimedInbox {
    pub fn new() -> Self {
        Self::default()
    }

    /// Queues bytes readable from `at` (a boot banner, say).
    pub fn push(&mut self, at: Duration, bytes: Vec<u8>) {
        self.free_at = self.free_at.max(at);
        self.queue.push_back((at, bytes));
    }

    /// Queues a session's outputs for a command of `command_len` characters that
    /// arrived at `arrival`, `char_time` a character each way (zero for an instant
    /// wire), stalls as they say.
    pub fn deliver(
        &mut self,
        outputs: Vec<Output>,
        arrival: Duration,
        command_len: usize,
        char_time: Duration,
    ) -> Result<(), Closed> {
        let mut at = (arrival + char_time * chars(command_len)).max(self.free_at);
        for output in outputs {
            match output {
                Output::Stall(pause) => at += pause,
                Output::Close => return Err(Closed),
                Output::Bytes(reply) => {
                    at += char_time * chars(reply.len());
                    self.queue.push_back((at, reply));
                }
            }
            self.free_at = at;
        }
        Ok(())
    }

    /// Reads into `buf` what is readable by `now + timeout`: how many bytes, and the
    /// clock after the wait (when they became readable, or the deadline).
    pub fn read(&mut self, buf: &mut [u8], now: Duration, timeout: Duration) -> (usize, Duration) {
        let deadline = now + timeout;
        let Some((ready_at, mut bytes)) = self.queue.pop_front() else {
            return (0, deadline);
        };
        if ready_at > deadline {
            self.queue.push_front((ready_at, bytes));
            return (0, deadline);
        }
        let n = buf.len().min(bytes.len());
        buf[..n].copy_from_slice(&bytes[..n]);
        if n < bytes.len() {
            self.queue.push_front((ready_at, bytes.split_off(n)));
        }
        (n, now.max(ready_at))
    }

    /// Throws away what is readable by `now`.
    pub fn discard(&mut self, now: Duration) {
        self.queue.retain(|(at, _)| *at > now);
    }
}

fn chars(n: usize) -> u32 {
    u32::try_from(n).unwrap_or(u32::MAX)
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn replies_come_after_their_wire_time_in_order_and_a_stall_delays_the_rest() {
        let mut inbox = TimedInbox::new();
        let outputs = vec![
            Output::Bytes(b"a\r\n".to_vec()),
            Output::Stall(100 * MS),
            Output::Bytes(b"b\r\n".to_vec()),
        ];
        // A 2-character command at 10 ms, 1 ms a character.
        inbox.deliver(outputs, 10 * MS, 2, MS).expect("open");
        let mut buf = [0u8; 8];
        // Nothing before the first reply's last byte, at 10 + 2 + 3 ms.
        assert_eq!(inbox.read(&mut buf, 10 * MS, 4 * MS), (0, 14 * MS));
        assert_eq!(inbox.read(&mut buf, 14 * MS, 10 * MS), (3, 15 * MS));
        assert_eq!(&buf[..3], b"a\r\n");
        // The second after the stall: 15 + 100 + 3 ms.
        assert_eq!(inbox.read(&mut buf, 15 * MS, 50 * MS).0, 0);
        assert_eq!(inbox.read(&mut buf, 65 * MS, 100 * MS), (3, 118 * MS));
        // A later command's reply waits for the wire.
        inbox
            .deliver(vec![Output::Bytes(b"c\r\n".to_vec())], 20 * MS, 2, MS)
            .expect("open");
        assert_eq!(
            inbox.read(&mut buf, 20 * MS, Duration::from_secs(1)),
            (3, 121 * MS)
        );
    }

    #[test]
    fn a_small_buffer_reads_a_reply_in_pieces_and_a_close_is_said() {
        let mut inbox = TimedInbox::new();
        inbox.push(Duration::ZERO, b"hello".to_vec());
        let mut buf = [0u8; 2];
        assert_eq!(inbox.read(&mut buf, Duration::ZERO, MS).0, 2);
        assert_eq!(inbox.read(&mut buf, Duration::ZERO, MS).0, 2);
        assert_eq!(inbox.read(&mut buf, Duration::ZERO, MS).0, 1);
        assert_eq!(&buf[..1], b"o");
        assert_eq!(inbox.deliver(vec![Output::Close], MS, 1, MS), Err(Closed));
        inbox.push(5 * MS, b"x".to_vec());
        inbox.discard(5 * MS);
        assert_eq!(inbox.read(&mut buf, 5 * MS, MS).0, 0);
    }
}
