//! The world in real time, each robot on its own pseudo-terminal.
//!
//! One thread steps the physics on the wall clock; one thread per robot owns the
//! master side of that robot's pty, feeds what the client writes to the robot's
//! [`Session`] and writes the replies back, paced as a real serial wire would.

use std::io::{self, Read, Write};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::{self, JoinHandle};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use hal_sim::World;
use serialport::{SerialPort, TTYPort};
use tracker_core::time::{ROBOT_CLOCK_EPOCH_UNIX_S, Span, Time};

use crate::faults::{FaultConfig, FaultConfigError};
use crate::session::{Output, Session};
use crate::truth::{self, TruthRecording};
use run_record::Truth;

/// Bits on the wire per character (8N2).
use khepera_protocol::BITS_PER_CHAR;

/// The longest any thread sleeps or blocks before looking at the stop flag.
const STOP_POLL: Duration = Duration::from_millis(10);

/// `TTYPort::pair` is not thread-safe on every platform (`ptsname`).
static PTY_LOCK: Mutex<()> = Mutex::new(());

#[derive(Debug, Clone, PartialEq)]
pub struct EmulatorConfig {
    /// The wire speed whose timing the replies follow (the pty itself has none).
    pub baud: u32,
    pub faults: FaultConfig,
    /// World time between two truth samples.
    pub truth_period_s: f64,
    /// Hold the target at its start until every robot's port has received a wheel
    /// command (`D`), so that trackers started one after the other, and slow to connect
    /// on a faulty line, find it where it began. The robots' bodies obey their own
    /// commands from the first byte either way.
    pub wait_for_ports: bool,
}

impl Default for EmulatorConfig {
    fn default() -> Self {
        Self {
            baud: 9600,
            faults: FaultConfig::default(),
            truth_period_s: 0.1,
            wait_for_ports: false,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum EmuError {
    #[error("baud rate {0}: must be positive")]
    Baud(u32),
    #[error("truth period {0} s: must be a positive number of seconds")]
    TruthPeriod(f64),
    #[error("faults: {0}")]
    Faults(#[from] FaultConfigError),
    #[error("cannot create a pseudo-terminal for robot {robot}: {source}")]
    Pty {
        robot: u8,
        source: serialport::Error,
    },
    #[error("the pseudo-terminal of robot {robot} has no device path")]
    NoDevicePath { robot: u8 },
    #[error("cannot start the {what} thread: {source}")]
    Thread { what: String, source: io::Error },
}

pub struct Emulator {
    world: Arc<Mutex<World>>,
    truth: Arc<Mutex<Vec<Truth>>>,
    stop: Arc<AtomicBool>,
    /// Per robot: its port has received a wheel command.
    spoken: Arc<Vec<AtomicBool>>,
    /// When the target started (the run's time 0, where the truth starts): on this
    /// machine's clock, and on the robots' clock.
    started: Arc<Mutex<Option<(Instant, Time)>>>,
    threads: Vec<JoinHandle<()>>,
    /// Held open so that a client closing its end does not hang up the master.
    slaves: Vec<TTYPort>,
    paths: Vec<PathBuf>,
    radio_ids: Vec<u8>,
}

/// A poisoned lock only means another thread panicked; the world is still usable.
fn lock<T>(mutex: &Mutex<T>) -> MutexGuard<'_, T> {
    mutex
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// Sleeps until `deadline` in short naps; false if the stop flag came up first.
fn sleep_until(deadline: Instant, stop: &AtomicBool) -> bool {
    loop {
        if stop.load(Ordering::Relaxed) {
            return false;
        }
        let now = Instant::now();
        if now >= deadline {
            return true;
        }
        thread::sleep((deadline - now).min(STOP_POLL));
    }
}

impl Emulator {
    /// Starts the world clock (the robots obey from now; the target starts now, or with
    /// `wait_for_ports` the moment the last robot's port receives a command) and one
    /// pty per robot.
    pub fn start(world: World, config: EmulatorConfig) -> Result<Emulator, EmuError> {
        Self::start_recording(world, config, None)
    }

    /// [`Emulator::start`], writing the truth to `truth_out` as it is sampled, each
    /// sample in a block of its own, so a killed emulator leaves the truth up to its
    /// last sample; the record is ended when the emulator shuts down.
    pub fn start_recording(
        world: World,
        config: EmulatorConfig,
        truth_out: Option<TruthRecording>,
    ) -> Result<Emulator, EmuError> {
        if config.baud == 0 {
            return Err(EmuError::Baud(config.baud));
        }
        let period = match Span::from_secs_f64(config.truth_period_s) {
            Ok(period) if period > Span::ZERO => period,
            _ => return Err(EmuError::TruthPeriod(config.truth_period_s)),
        };
        config.faults.validate()?;
        let radio_ids: Vec<u8> = (0..world.robot_count())
            .map(|i| world.radio_id(i))
            .collect();
        let mut masters = Vec::new();
        let mut slaves = Vec::new();
        let mut paths = Vec::new();
        for &robot in &radio_ids {
            let (master, slave) = open_pty(robot)?;
            paths.push(PathBuf::from(
                slave.name().ok_or(EmuError::NoDevicePath { robot })?,
            ));
            masters.push(master);
            slaves.push(slave);
        }
        let truth = Arc::new(Mutex::new(Vec::new()));
        let mut emulator = Emulator {
            world: Arc::new(Mutex::new(world)),
            truth,
            stop: Arc::new(AtomicBool::new(false)),
            spoken: Arc::new(
                (0..radio_ids.len())
                    .map(|_| AtomicBool::new(!config.wait_for_ports))
                    .collect(),
            ),
            started: Arc::new(Mutex::new(None)),
            threads: Vec::new(),
            slaves,
            paths,
            radio_ids,
        };
        let start = Instant::now();
        let clock = WorldClock {
            world: Arc::clone(&emulator.world),
            truth: Arc::clone(&emulator.truth),
            truth_out,
            stop: Arc::clone(&emulator.stop),
            spoken: Arc::clone(&emulator.spoken),
            started: Arc::clone(&emulator.started),
            truth_period: period,
        };
        // On an error, dropping `emulator` stops the threads already started.
        emulator.spawn("world".to_string(), move || clock.run())?;
        for (index, master) in masters.into_iter().enumerate() {
            let port = RobotPort {
                index,
                radio_id: emulator.radio_ids[index],
                master,
                session: Session::new(config.faults.clone(), index),
                world: Arc::clone(&emulator.world),
                stop: Arc::clone(&emulator.stop),
                spoken: Arc::clone(&emulator.spoken),
                wire: Wire::new(config.baud, start),
            };
            let name = format!("robot {}", emulator.radio_ids[index]);
            emulator.spawn(name, move || port.run())?;
        }
        tracing::info!(
            robots = emulator.paths.len(),
            baud = config.baud,
            "emulator running"
        );
        Ok(emulator)
    }

    fn spawn(
        &mut self,
        what: String,
        body: impl FnOnce() + Send + 'static,
    ) -> Result<(), EmuError> {
        let handle = thread::Builder::new()
            .name(format!("khepera-emu {what}"))
            .spawn(body)
            .map_err(|source| EmuError::Thread { what, source })?;
        self.threads.push(handle);
        Ok(())
    }

    /// Each robot's serial device, in world (scenario) order.
    pub fn device_paths(&self) -> Vec<PathBuf> {
        self.paths.clone()
    }

    /// Each robot's radio id, in world order.
    pub fn radio_ids(&self) -> Vec<u8> {
        self.radio_ids.clone()
    }

    /// When the target started: `None` while it waits for the robots' ports.
    pub fn started(&self) -> Option<Instant> {
        lock(&self.started).map(|(instant, _)| instant)
    }

    /// When the target started on the robots' clock (the truth's start).
    pub fn world_start(&self) -> Option<Time> {
        lock(&self.started).map(|(_, clock)| clock)
    }

    /// Per robot: whether the target is in its camera's view in `truth`.
    pub fn in_view(&self, truth: &Truth) -> Vec<bool> {
        truth::in_view(&lock(&self.world), truth)
    }

    /// The robots (by radio id) whose ports have not received a wheel command yet.
    pub fn silent_robots(&self) -> Vec<u8> {
        self.radio_ids
            .iter()
            .zip(self.spoken.iter())
            .filter(|(_, spoken)| !spoken.load(Ordering::Relaxed))
            .map(|(id, _)| *id)
            .collect()
    }

    /// The truth recorded so far on the robots' clock, one sample per truth period
    /// from the target's start (none before it starts).
    pub fn truth(&self) -> Vec<Truth> {
        lock(&self.truth).clone()
    }

    /// Runs `f` on the world, holding it still: for inspection and tests.
    pub fn with_world<R>(&self, f: impl FnOnce(&mut World) -> R) -> R {
        f(&mut lock(&self.world))
    }

    /// Stops every thread and waits for them.
    pub fn shutdown(mut self) {
        self.stop_threads();
    }

    fn stop_threads(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for handle in self.threads.drain(..) {
            if handle.join().is_err() {
                tracing::error!("an emulator thread panicked");
            }
        }
        self.slaves.clear();
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        self.stop_threads();
    }
}

/// A pseudo-terminal pair (master, slave), opened under the lock every pair in this
/// process is opened under.
pub fn pty_pair() -> serialport::Result<(TTYPort, TTYPort)> {
    let _guard = lock(&PTY_LOCK);
    TTYPort::pair()
}

fn open_pty(robot: u8) -> Result<(TTYPort, TTYPort), EmuError> {
    let pty_error = |source| EmuError::Pty { robot, source };
    let (mut master, slave) = pty_pair().map_err(pty_error)?;
    // Short reads, so the robot thread sees the stop flag in time.
    master.set_timeout(STOP_POLL).map_err(pty_error)?;
    Ok((master, slave))
}

/// The world thread: physics steps on deadlines computed from the start instant, so
/// the clock never drifts; a late thread steps several times to catch up.
struct WorldClock {
    world: Arc<Mutex<World>>,
    truth: Arc<Mutex<Vec<Truth>>>,
    truth_out: Option<TruthRecording>,
    stop: Arc<AtomicBool>,
    spoken: Arc<Vec<AtomicBool>>,
    started: Arc<Mutex<Option<(Instant, Time)>>>,
    truth_period: Span,
}

impl WorldClock {
    fn run(mut self) {
        self.step_until_stopped();
        if let Some(recording) = self.truth_out.take() {
            let path = recording.path().display().to_string();
            if let Err(error) = recording.end() {
                tracing::error!(%error, path, "cannot end the truth record");
            }
        }
    }

    fn step_until_stopped(&mut self) {
        let start = Instant::now();
        // World time 0 on the trackers' clock, so the truth lines up with their records.
        let world_start = robot_clock_now();
        let step = lock(&self.world).physics_step();
        let step_s = step.as_secs_f64();
        // Each robot's body obeys its own commands from the first byte, as a robot
        // does; only the target waits for every port to hear from its tracker, so
        // trackers started seconds apart find it where it began.
        lock(&self.world).hold_targets();
        let mut steps: u64 = 0;
        let mut next_truth: Option<Time> = None;
        loop {
            let deadline = start + Duration::from_secs_f64(step_s * (steps + 1) as f64);
            if !sleep_until(deadline, &self.stop) {
                return;
            }
            // At least the step whose deadline passed, more if the thread was late.
            let due = ((start.elapsed().as_secs_f64() / step_s).floor() as u64).max(steps + 1);
            let shared = Arc::clone(&self.world);
            let mut world = lock(&shared);
            while steps < due {
                world.step();
                steps += 1;
                if next_truth.is_none() && self.spoken.iter().all(|s| s.load(Ordering::Relaxed)) {
                    next_truth = Some(self.release(&mut world, start, world_start, step, steps));
                }
                if let Some(next) = next_truth.as_mut()
                    && world.now() >= *next
                {
                    let sample = truth::truth_of(&world, world_start + (world.now() - Time::ZERO));
                    self.keep(sample);
                    while *next <= world.now() {
                        *next = *next + self.truth_period;
                    }
                }
            }
        }
    }

    /// Lets the target go at the world's current step: the run's time 0, where the
    /// truth starts (its first sample now). Returns when the next sample is due.
    fn release(
        &mut self,
        world: &mut World,
        start: Instant,
        world_start: Time,
        step: Span,
        steps: u64,
    ) -> Time {
        world.release_targets();
        let released = world.now();
        let on_robot_clock = world_start + (released - Time::ZERO);
        let instant = start + Duration::from_micros(step.times(steps as i64).as_micros() as u64);
        *lock(&self.started) = Some((instant, on_robot_clock));
        if let Some(recording) = &mut self.truth_out
            && let Err(error) = recording.start(on_robot_clock)
        {
            tracing::error!(%error, "cannot write the truth; it is kept in memory only");
            self.truth_out = None;
        }
        let first = truth::truth_of(world, on_robot_clock);
        self.keep(first);
        released + self.truth_period
    }
}

/// The robots' clock now (microseconds since [`ROBOT_CLOCK_EPOCH_UNIX_S`]).
fn robot_clock_now() -> Time {
    let unix_us = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_micros()).unwrap_or(i64::MAX));
    let epoch_us = (ROBOT_CLOCK_EPOCH_UNIX_S as i64).saturating_mul(1_000_000);
    Time::from_micros(unix_us.saturating_sub(epoch_us))
}

impl WorldClock {
    /// Keeps a sample, and writes it to the truth record if there is one; a failed
    /// write is reported once and the truth is kept in memory only.
    fn keep(&mut self, sample: Truth) {
        if let Some(recording) = &mut self.truth_out
            && let Err(error) = recording.sample(&sample)
        {
            tracing::error!(%error, "cannot write the truth; it is kept in memory only");
            self.truth_out = None;
        }
        lock(&self.truth).push(sample);
    }
}

/// The timing of the emulated wire: a pty moves bytes at once, a 9600-baud cable
/// does not, and the driver's time-outs are computed for the cable.
struct Wire {
    baud: u32,
    /// When the last byte written so far would have left the robot.
    free_at: Instant,
}

impl Wire {
    fn new(baud: u32, now: Instant) -> Self {
        Self { baud, free_at: now }
    }

    fn time(&self, chars: usize) -> Duration {
        Duration::from_secs_f64(chars as f64 * f64::from(BITS_PER_CHAR) / f64::from(self.baud))
    }
}

/// What became of a robot's port.
enum Flow {
    Open,
    Closed,
}

/// One robot's thread: the pty master and the robot's session.
struct RobotPort {
    index: usize,
    radio_id: u8,
    master: TTYPort,
    session: Session,
    world: Arc<Mutex<World>>,
    stop: Arc<AtomicBool>,
    /// Set when this port first receives a command.
    spoken: Arc<Vec<AtomicBool>>,
    wire: Wire,
}

impl RobotPort {
    fn run(mut self) {
        // Power-up: the banner waits in the pty until a client opens it and reads.
        let banner = {
            let mut world = lock(&self.world);
            self.session.power_up(&mut world, self.index)
        };
        let _ = self.deliver(banner, Instant::now(), 0);
        let mut buf = [0u8; 512];
        // Bytes of the command line being received, for its wire time.
        let mut line_bytes = 0usize;
        let mut warned = false;
        while !self.stop.load(Ordering::Relaxed) {
            let n = match self.master.read(&mut buf) {
                Ok(n) => n,
                Err(e) if e.kind() == io::ErrorKind::TimedOut => continue,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(error) => {
                    // Not expected while the slave is held open; do not spin on it.
                    if !warned {
                        tracing::warn!(robot = self.radio_id, %error, "pty read failed");
                        warned = true;
                    }
                    thread::sleep(STOP_POLL);
                    continue;
                }
            };
            if n == 0 {
                thread::sleep(STOP_POLL);
                continue;
            }
            let arrival = Instant::now();
            let chunk = &buf[..n];
            // One line at a time, so each reply is paced from its own command.
            for piece in chunk.split_inclusive(|&b| b == b'\r' || b == b'\n') {
                // A wheel command is the control loop's first act: connecting (and, on
                // a faulty line, retrying its set-up) may take seconds before it.
                if line_bytes == 0 && piece.first() == Some(&b'D') {
                    self.spoken[self.index].store(true, Ordering::Relaxed);
                }
                line_bytes += piece.len();
                let outputs = {
                    let mut world = lock(&self.world);
                    self.session.receive(piece, &mut world, self.index)
                };
                let command_bytes = line_bytes;
                if piece.last().is_some_and(|&b| b == b'\r' || b == b'\n') {
                    line_bytes = 0;
                }
                if let Flow::Closed = self.deliver(outputs, arrival, command_bytes) {
                    tracing::info!(robot = self.radio_id, "port closed by fault injection");
                    return;
                }
            }
        }
    }

    /// Writes the outputs of one command line, each when the emulated wire would
    /// have delivered its last byte.
    fn deliver(&mut self, outputs: Vec<Output>, arrival: Instant, command_bytes: usize) -> Flow {
        if outputs.is_empty() {
            return Flow::Open;
        }
        let mut at = (arrival + self.wire.time(command_bytes)).max(self.wire.free_at);
        for output in outputs {
            match output {
                Output::Stall(duration) => at += duration,
                Output::Close => return Flow::Closed,
                Output::Bytes(bytes) => {
                    at += self.wire.time(bytes.len());
                    if !sleep_until(at, &self.stop) {
                        return Flow::Open;
                    }
                    if let Err(error) = self.write(&bytes) {
                        tracing::warn!(robot = self.radio_id, %error, "pty write failed");
                    }
                }
            }
            self.wire.free_at = at;
        }
        Flow::Open
    }

    /// Writes everything unless the emulator stops; a full pty buffer (a client that
    /// does not read) only delays.
    fn write(&mut self, mut bytes: &[u8]) -> io::Result<()> {
        while !bytes.is_empty() {
            if self.stop.load(Ordering::Relaxed) {
                return Ok(());
            }
            match self.master.write(bytes) {
                Ok(0) => return Err(io::ErrorKind::WriteZero.into()),
                Ok(n) => bytes = &bytes[n..],
                Err(e)
                    if matches!(
                        e.kind(),
                        io::ErrorKind::TimedOut | io::ErrorKind::Interrupted
                    ) => {}
                Err(e) => return Err(e),
            }
        }
        Ok(())
    }
}
