//! The byte pipe under the driver: a serial port, or anything else that moves bytes
//! (an in-memory emulator in tests).

use std::io;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// A narrow, blocking byte transport.
pub trait Transport: Send {
    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()>;

    /// Reads what arrives within `timeout` into `buf`; `Ok(0)` when nothing came.
    fn read_timeout(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize>;

    /// Throws away whatever is waiting to be read.
    fn discard_input(&mut self) -> io::Result<()>;

    /// The clock the link times its replies on: time since an arbitrary start, never
    /// going back. A port's is the host's ([`host_clock`]); a simulated transport's
    /// moves only as its reads wait, so time-outs and stalls are tested without
    /// sleeping.
    fn now(&self) -> Duration {
        host_clock()
    }
}

/// The host's monotonic clock, from the first time it is read.
pub fn host_clock() -> Duration {
    static START: OnceLock<Instant> = OnceLock::new();
    START.get_or_init(Instant::now).elapsed()
}

/// The Khepera II link framing: 8 data bits, no parity, 2 stop bits, no flow control.
pub struct SerialTransport {
    port: Box<dyn serialport::SerialPort>,
}

impl SerialTransport {
    pub fn open(path: &str, baud: u32) -> Result<Self, serialport::Error> {
        let port = serialport::new(path, baud)
            .data_bits(serialport::DataBits::Eight)
            .parity(serialport::Parity::None)
            .stop_bits(serialport::StopBits::Two)
            .flow_control(serialport::FlowControl::None)
            .timeout(Duration::from_millis(50))
            .open()?;
        Ok(Self { port })
    }
}

impl SerialTransport {
    /// A second handle on the same port, for a watchdog that must stop the wheels
    /// while the control loop is stuck in a read.
    pub fn try_clone(&self) -> Result<Self, serialport::Error> {
        Ok(Self {
            port: self.port.try_clone()?,
        })
    }
}

impl Transport for SerialTransport {
    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        // No flush: draining the output only waits for the wire (the reply time-out
        // already allows for it), and a signal during the wait would fail the write.
        self.port.write_all(bytes)
    }

    fn read_timeout(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        // serialport rejects a zero timeout on some platforms.
        self.port
            .set_timeout(timeout.max(Duration::from_millis(1)))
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

    fn read_timeout(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        use std::io::Read as _;
        self.stream
            .set_read_timeout(Some(timeout.max(Duration::from_millis(1))))?;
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
        while self.read_timeout(&mut buf, Duration::from_millis(1))? > 0 {}
        Ok(())
    }
}
