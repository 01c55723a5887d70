//! The byte pipe under the driver: a serial port, or anything else that moves bytes
//! (an in-memory emulator in tests).

use std::io::{self, Read as _, Write as _};

use serialport::SerialPort as _;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use tracker_core::time::{Cancel, Clock, ReadClock, Span, Time, Waited};

/// A narrow, blocking byte transport. It has no clock: the link reads the one it is
/// given ([`HostClock`] over a port; a simulated line's over an in-memory one, which
/// its reads move).
pub trait Transport: Send {
    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()>;

    /// Reads what arrives within `timeout` into `buf`; `Ok(0)` when nothing came.
    fn read_timeout(&mut self, buf: &mut [u8], timeout: Span) -> io::Result<usize>;

    /// Throws away whatever is waiting to be read.
    fn discard_input(&mut self) -> io::Result<()>;
}

/// The host's monotonic clock, counted from the first time any is read.
#[derive(Debug, Clone, Copy, Default)]
pub struct HostClock;

impl ReadClock for HostClock {
    fn now(&self) -> Time {
        static START: OnceLock<Instant> = OnceLock::new();
        let elapsed = START.get_or_init(Instant::now).elapsed();
        Time::from_micros(i64::try_from(elapsed.as_micros()).unwrap_or(i64::MAX))
    }
}

/// The longest a host wait sleeps before it asks its cancel again.
const CANCEL_POLL: Duration = Duration::from_millis(50);

/// Waits by sleeping, in slices short enough that a cancel (Ctrl-C) is seen within
/// [`CANCEL_POLL`].
impl Clock for HostClock {
    fn wait_until(&mut self, deadline: Time, cancel: &dyn Cancel) -> Waited {
        loop {
            if cancel.is_cancelled() {
                return Waited::Cancelled;
            }
            let remaining = deadline - self.now();
            if remaining <= Span::ZERO {
                return Waited::Reached;
            }
            let micros = remaining.as_micros().unsigned_abs();
            std::thread::sleep(Duration::from_micros(micros).min(CANCEL_POLL));
        }
    }
}

/// A clock that moves only when told, shared by a simulated transport (whose reads
/// wait on it by moving it) and the link that reads it: time-outs without sleeping.
#[derive(Debug, Clone, Default)]
pub struct SharedClock(std::sync::Arc<std::sync::atomic::AtomicI64>);

impl SharedClock {
    pub fn new() -> Self {
        Self::default()
    }

    /// Moves the clock on to `to`; never back.
    pub fn advance_to(&self, to: Time) {
        self.0
            .fetch_max(to.as_micros(), std::sync::atomic::Ordering::Relaxed);
    }

    /// Moves the clock on by `by`.
    pub fn advance(&self, by: Span) {
        self.advance_to(self.now() + by.max(Span::ZERO));
    }
}

impl ReadClock for SharedClock {
    fn now(&self) -> Time {
        Time::from_micros(self.0.load(std::sync::atomic::Ordering::Relaxed))
    }
}

/// A span as the OS's wait: at least a millisecond (serialport rejects a zero
/// time-out on some platforms; a negative span is none).
fn os_timeout(timeout: Span) -> Duration {
    Duration::from_micros(u64::try_from(timeout.as_micros()).unwrap_or(0))
        .max(Duration::from_millis(1))
}

/// The Khepera II link framing: 8 data bits, no parity, 2 stop bits, no flow control.
pub struct SerialTransport {
    port: serialport::TTYPort,
}

impl SerialTransport {
    pub fn open(path: &str, baud: u32) -> Result<Self, serialport::Error> {
        let port = serialport::new(path, baud)
            .data_bits(serialport::DataBits::Eight)
            .parity(serialport::Parity::None)
            .stop_bits(serialport::StopBits::Two)
            .flow_control(serialport::FlowControl::None)
            .timeout(Duration::from_millis(50))
            .open_native()?;
        Ok(Self { port })
    }
}

impl SerialTransport {
    /// A second handle on the same port, for a watchdog that must stop the wheels
    /// while the control loop is stuck in a read.
    pub fn try_clone(&self) -> Result<Self, serialport::Error> {
        Ok(Self {
            port: self.port.try_clone_native()?,
        })
    }

    /// A plain write handle on the same port (the same open file, so its settings and
    /// its lock), for the control loop to stop the wheels with if its supervisor is
    /// lost ([`crate::guard`]).
    pub fn stop_handle(&self) -> io::Result<std::fs::File> {
        use std::os::fd::{AsRawFd as _, BorrowedFd};
        // SAFETY: the descriptor is the port's, open for as long as `self` is.
        let port = unsafe { BorrowedFd::borrow_raw(self.port.as_raw_fd()) };
        let fd = port.try_clone_to_owned()?;
        Ok(std::fs::File::from(fd))
    }
}

impl Transport for SerialTransport {
    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        // No flush: draining the output only waits for the wire (the reply time-out
        // already allows for it), and a signal during the wait would fail the write.
        self.port.write_all(bytes)
    }

    fn read_timeout(&mut self, buf: &mut [u8], timeout: Span) -> io::Result<usize> {
        self.port
            .set_timeout(os_timeout(timeout))
            .map_err(io::Error::other)?;
        match self.port.read(buf) {
            Ok(n) => Ok(n),
            // A signal (Ctrl-C) interrupts the wait: nothing arrived, the caller decides.
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::TimedOut | io::ErrorKind::Interrupted
                ) =>
            {
                Ok(0)
            }
            Err(e) => Err(e),
        }
    }

    fn discard_input(&mut self) -> io::Result<()> {
        self.port
            .clear(serialport::ClearBuffer::Input)
            .map_err(io::Error::other)
    }
}

/// A control loop's side of the supervisor's relay (see [`crate::relay`]): the bytes
/// go through a Unix socket to the process that holds the serial port.
pub struct StreamTransport {
    stream: std::os::unix::net::UnixStream,
}

impl StreamTransport {
    pub fn connect(path: &std::path::Path) -> io::Result<Self> {
        Ok(Self {
            stream: std::os::unix::net::UnixStream::connect(path)?,
        })
    }
}

impl Transport for StreamTransport {
    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        use std::io::Write as _;
        self.stream.write_all(bytes)
    }

    fn read_timeout(&mut self, buf: &mut [u8], timeout: Span) -> io::Result<usize> {
        use std::io::Read as _;
        self.stream.set_read_timeout(Some(os_timeout(timeout)))?;
        match self.stream.read(buf) {
            // The supervisor closed its side: the port is gone for this loop.
            Ok(0) => Err(io::Error::from(io::ErrorKind::UnexpectedEof)),
            Ok(n) => Ok(n),
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock
                        | io::ErrorKind::TimedOut
                        | io::ErrorKind::Interrupted
                ) =>
            {
                Ok(0)
            }
            Err(e) => Err(e),
        }
    }

    fn discard_input(&mut self) -> io::Result<()> {
        let mut buf = [0u8; 256];
        while self.read_timeout(&mut buf, Span::from_millis(1))? > 0 {}
        Ok(())
    }
}
