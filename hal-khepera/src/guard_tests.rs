use std::collections::VecDeque;
use std::os::unix::net::UnixStream;

use super::*;
use crate::transport::SharedClock;

/// One look at a scripted beat line.
#[derive(Clone, Copy)]
enum Look {
    /// A beat was waiting.
    Beat,
    /// Nothing came within the look's wait (the clock moves by it).
    Quiet,
    /// The loop itself was frozen this long; the beats sent meanwhile were waiting.
    FrozenHere(Span),
    /// The line closed.
    Closed,
}

/// A beat line that plays `looks`, then stays quiet; `looks_taken` counts its reads.
struct Script {
    clock: SharedClock,
    looks: VecDeque<Look>,
    looks_taken: usize,
}

impl Script {
    fn new(looks: impl IntoIterator<Item = Look>) -> Self {
        Self {
            clock: SharedClock::new(),
            looks: looks.into_iter().collect(),
            looks_taken: 0,
        }
    }
}

impl BeatSource for Script {
    fn read_beats(&mut self, timeout: Span) -> io::Result<usize> {
        self.looks_taken += 1;
        match self.looks.pop_front().unwrap_or(Look::Quiet) {
            Look::Beat => Ok(1),
            Look::Quiet => {
                self.clock.advance(timeout);
                Ok(0)
            }
            Look::FrozenHere(pause) => {
                self.clock.advance(pause);
                Ok(3)
            }
            Look::Closed => Err(io::ErrorKind::UnexpectedEof.into()),
        }
    }
}

const WATCHDOG: Span = Span::from_millis(500);

#[test]
fn a_silent_supervisor_is_frozen_once_the_silence_passes_the_watchdog() {
    let mut line = Script::new([Look::Beat]);
    let clock = line.clock.clone();
    let lost = watch(&mut line, &clock, WATCHDOG, &AtomicBool::new(false));
    // 20 ms looks: 25 of them make 500 ms, which is not yet past the watchdog.
    assert_eq!(
        lost,
        Some(SupervisorLost::Frozen {
            silent: Span::from_millis(520)
        })
    );
    assert_eq!(line.looks_taken, 1 + 26);
}

#[test]
fn beats_keep_the_supervisor_alive() {
    // A beat every fourth look (80 ms) for a long while, then the watch is disarmed.
    let looks = (0..400).map(|i| if i % 4 == 0 { Look::Beat } else { Look::Quiet });
    let mut line = Script::new(looks);
    let clock = line.clock.clone();
    let disarmed = AtomicBool::new(false);
    let mut counting = Counting {
        inner: &mut line,
        disarm_after: 400,
        disarmed: &disarmed,
    };
    assert_eq!(watch(&mut counting, &clock, WATCHDOG, &disarmed), None);
    assert!(clock.now() > Time::from_millis(5000), "{:?}", clock.now());
}

#[test]
fn a_loop_that_was_frozen_itself_finds_the_beats_that_waited() {
    let looks = [Look::Beat, Look::FrozenHere(Span::from_secs(5)), Look::Beat];
    let mut line = Script::new(looks);
    let clock = line.clock.clone();
    let lost = watch(&mut line, &clock, WATCHDOG, &AtomicBool::new(false));
    // Only the silence after the last beat counts.
    assert_eq!(
        lost,
        Some(SupervisorLost::Frozen {
            silent: Span::from_millis(520)
        })
    );
    assert_eq!(clock.now(), Time::ZERO + Span::from_millis(5520));
}

#[test]
fn a_closed_line_is_a_supervisor_that_died() {
    let mut line = Script::new([Look::Beat, Look::Quiet, Look::Closed]);
    let clock = line.clock.clone();
    let lost = watch(&mut line, &clock, WATCHDOG, &AtomicBool::new(false));
    assert_eq!(lost, Some(SupervisorLost::Died));
    assert_eq!(line.looks_taken, 3);
}

/// Sets `disarmed` after `disarm_after` looks.
struct Counting<'a> {
    inner: &'a mut Script,
    disarm_after: usize,
    disarmed: &'a AtomicBool,
}

impl BeatSource for Counting<'_> {
    fn read_beats(&mut self, timeout: Span) -> io::Result<usize> {
        let read = self.inner.read_beats(timeout);
        if self.inner.looks_taken >= self.disarm_after {
            self.disarmed.store(true, Ordering::Relaxed);
        }
        read
    }
}

#[test]
fn the_take_over_gives_notice_before_it_stops_the_wheels() {
    let (mut line, mut port) = (Vec::new(), Vec::new());
    let taken = take_over(&mut line, &mut port, SupervisorLost::Died);
    assert_eq!(line, [SUPERSEDED]);
    assert_eq!(port, b"\nD,0,0\nD,0,0\nD,0,0\n");
    assert_eq!(taken.stop_sent, Ok(()));
    assert!(
        taken.to_string().contains("stopped the wheels itself"),
        "{taken}"
    );
}

#[test]
fn the_supervisor_reads_the_notice_and_beats_on_its_period() {
    let (supervisor_end, mut loop_end) = UnixStream::pair().expect("a socket pair");
    supervisor_end.set_nonblocking(true).expect("non-blocking");
    let mut line = BeatLine::new(supervisor_end);
    for ms in [0, 40, 99, 100, 150, 200] {
        line.beat(Time::from_millis(ms));
    }
    assert!(!line.superseded(), "nothing came from the loop");
    loop_end.set_nonblocking(true).expect("non-blocking");
    let mut beats = [0u8; 16];
    assert_eq!(
        loop_end.read(&mut beats).expect("beats"),
        3,
        "at 0, 100 and 200 ms"
    );
    loop_end.write_all(&[SUPERSEDED]).expect("notice");
    assert!(line.superseded());
    assert!(line.superseded(), "and stays so");
}

/// A guard on the host's clock with a long watchdog, its beat line's other end, the
/// robot's side of its port, and the run's stop.
struct Watched {
    supervisor_end: UnixStream,
    robot_side: UnixStream,
    stop: Arc<AtomicBool>,
    guard: SupervisorGuard,
}

fn watched() -> Watched {
    let (supervisor_end, loop_end) = UnixStream::pair().expect("a socket pair");
    let (port, robot_side) = UnixStream::pair().expect("a socket pair");
    let stop = Arc::new(AtomicBool::new(false));
    let guard = SupervisorGuard::start(
        loop_end,
        port,
        Span::from_secs(60),
        stop.clone(),
        crate::HostClock,
    )
    .expect("starts");
    Watched {
        supervisor_end,
        robot_side,
        stop,
        guard,
    }
}

#[test]
fn the_guard_stops_the_wheels_when_the_supervisor_dies() {
    let Watched {
        supervisor_end,
        mut robot_side,
        stop,
        guard,
    } = watched();
    assert_eq!(guard.took_over(), None);
    drop(supervisor_end);
    let taken = guard
        .wait_for_take_over(Duration::from_secs(30))
        .expect("took over");
    assert_eq!(taken.lost, SupervisorLost::Died);
    assert!(stop.load(Ordering::SeqCst), "the run is told to end");
    let mut sent = vec![0u8; 19];
    robot_side.read_exact(&mut sent).expect("the stop");
    assert_eq!(sent, b"\nD,0,0\nD,0,0\nD,0,0\n");
    assert_eq!(guard.disarm(), Some(taken));
}

#[test]
fn a_disarmed_guard_leaves_the_port_alone() {
    let Watched {
        supervisor_end,
        mut robot_side,
        stop,
        guard,
    } = watched();
    assert_eq!(guard.disarm(), None);
    drop(supervisor_end);
    drop(guard);
    assert!(!stop.load(Ordering::SeqCst));
    robot_side.set_nonblocking(true).expect("non-blocking");
    let mut sent = [0u8; 8];
    // The guard's end of the port is closed, with nothing written.
    assert_eq!(robot_side.read(&mut sent).expect("end of file"), 0);
}

#[test]
fn the_reasons_say_which_way_the_supervisor_was_lost() {
    assert_eq!(
        SupervisorLost::Died.to_string(),
        "the supervisor died (its beat line closed)"
    );
    let frozen = SupervisorLost::Frozen {
        silent: Span::from_millis(2_540),
    };
    assert_eq!(
        frozen.to_string(),
        "the supervisor froze (no heartbeat for 2.5 s)"
    );
}

#[test]
fn a_socket_line_reads_silence_as_nothing_and_its_close_as_an_error() {
    let (mut supervisor_end, mut loop_end) = UnixStream::pair().expect("a socket pair");
    assert_eq!(
        loop_end.read_beats(Span::from_millis(5)).expect("silence"),
        0
    );
    supervisor_end.write_all(&[BEAT, BEAT]).expect("beats");
    assert_eq!(loop_end.read_beats(Span::from_millis(5)).expect("beats"), 2);
    drop(supervisor_end);
    let closed = loop_end
        .read_beats(Span::from_millis(5))
        .expect_err("closed");
    assert_eq!(closed.kind(), io::ErrorKind::UnexpectedEof);
}
