use super::*;
use crate::transport::SharedClock;

/// A port on a simulated clock: nothing on it, or a device that answers every
/// write with bytes that are no reply (a robot at another rate).
struct Port {
    clock: SharedClock,
    noise: bool,
    ready: Vec<u8>,
    written: std::sync::Arc<std::sync::Mutex<Vec<u8>>>,
}

impl Transport for Port {
    fn write_all(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        if let Ok(mut written) = self.written.lock() {
            written.extend_from_slice(bytes);
        }
        if self.noise {
            self.ready.extend_from_slice(&[0xf0, 0x0f, 0xff]);
        }
        Ok(())
    }

    fn read_timeout(&mut self, buf: &mut [u8], timeout: Span) -> std::io::Result<usize> {
        if self.ready.is_empty() {
            self.clock.advance(timeout);
            return Ok(0);
        }
        let n = buf.len().min(self.ready.len());
        buf[..n].copy_from_slice(&self.ready[..n]);
        self.ready.drain(..n);
        Ok(n)
    }

    fn discard_input(&mut self) -> std::io::Result<()> {
        self.ready.clear();
        Ok(())
    }
}

/// Connects on a [`Port`]: the result, how long it took on the line's clock (the
/// failed robot's drop included) and what was written.
fn connect(noise: bool, baud: u32) -> (Result<KheperaRobot<Port>, KheperaError>, Span, String) {
    let clock = SharedClock::new();
    let written = std::sync::Arc::default();
    let port = Port {
        clock: clock.clone(),
        noise,
        ready: Vec::new(),
        written: std::sync::Arc::clone(&written),
    };
    let config = KheperaConfig {
        link: LinkConfig {
            baud,
            ..LinkConfig::default()
        },
        ..KheperaConfig::default()
    };
    let robot = KheperaRobot::connect_on(port, clock.clone(), config);
    let written = String::from_utf8_lossy(&written.lock().expect("written")).into_owned();
    (robot, clock.now() - Time::ZERO, written)
}

#[test]
fn a_port_with_nothing_on_it_fails_within_three_seconds_and_says_so() {
    for baud in [9600, 38400, 115_200] {
        let (robot, took, written) = connect(false, baud);
        let Err(error) = robot else {
            panic!("nothing answers at {baud}");
        };
        assert!(
            matches!(error, KheperaError::NoAnswer { baud: b, .. } if b == baud),
            "{error}"
        );
        assert!(took < Span::from_millis(3000), "{baud} baud: {took}");
        // It waited for a stalled robot first (1.2 s by default).
        assert!(took > Span::from_millis(1200), "{baud} baud: {took}");
        assert!(
            error.to_string().contains(&format!("at {baud} baud")),
            "{error}"
        );
        // Four short asks for the versions and a long one, then a stop for
        // safety, not waited for.
        assert_eq!(written, "B\nB\nB\nB\nB\nD,0,0\n", "{baud} baud");
    }
}

#[test]
fn bytes_that_make_no_reply_ask_whether_the_rate_is_right() {
    let (robot, took, _) = connect(true, 9600);
    let Err(error) = robot else {
        panic!("noise is no robot");
    };
    assert!(
        matches!(error, KheperaError::NoReply { baud: 9600, bytes } if bytes > 0),
        "{error}"
    );
    assert!(
        error.to_string().contains("is the robot set to this rate"),
        "{error}"
    );
    // Something is on the port: the link's retries are given their time.
    assert!(took > Span::from_millis(3000), "{took}");
}
