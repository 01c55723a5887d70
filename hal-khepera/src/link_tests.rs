use std::collections::VecDeque;

use super::*;
use khepera_protocol::{CameraCommand, RadioCommand};

/// Answers every write with the next scripted reply, at once; `late` comes, once,
/// this long after the first write.
/// Its clock is simulated: a read that waits moves it, so nothing sleeps.
struct Scripted {
    replies: VecDeque<&'static str>,
    ready: Vec<u8>,
    written: Vec<u8>,
    late: Option<(Span, &'static str)>,
    first_write: Option<Time>,
    /// When each write came, on the simulated clock.
    writes_at: Vec<Time>,
    clock: crate::transport::SharedClock,
    /// Set this flag once the clock reaches this time (a Ctrl-C mid-wait).
    cancel_at: Option<(Time, Arc<AtomicBool>)>,
}

impl Transport for Scripted {
    fn write_all(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        self.written.extend_from_slice(bytes);
        let now = self.clock.now();
        self.writes_at.push(now);
        self.first_write.get_or_insert(now);
        if let Some(reply) = self.replies.pop_front() {
            self.ready.extend_from_slice(reply.as_bytes());
        }
        Ok(())
    }

    fn read_timeout(&mut self, buf: &mut [u8], timeout: Span) -> std::io::Result<usize> {
        if self.ready.is_empty() {
            let now = self.clock.now();
            // As a port does: wait up to the time-out for the late bytes.
            let due = self
                .late
                .zip(self.first_write)
                .map(|((after, text), first)| (first + after, text));
            match due {
                Some((at, text)) if at <= now + timeout => {
                    self.clock.advance_to(at);
                    self.ready.extend_from_slice(text.as_bytes());
                    self.late = None;
                }
                _ => self.clock.advance(timeout),
            }
        }
        if let Some((at, flag)) = &self.cancel_at
            && self.clock.now() >= *at
        {
            flag.store(true, Ordering::Relaxed);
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

/// What was written to the robot, as text.
fn written(link: &Link<Scripted>) -> String {
    String::from_utf8(link.transport.written.clone()).expect("ASCII")
}

fn link(replies: &[&'static str]) -> Link<Scripted> {
    let transport = Scripted {
        replies: replies.iter().copied().collect(),
        ready: Vec::new(),
        written: Vec::new(),
        late: None,
        first_write: None,
        writes_at: Vec::new(),
        clock: crate::transport::SharedClock::new(),
        cancel_at: None,
    };
    let config = LinkConfig {
        retries: 1,
        drain_quiet_ms: 1,
        reply_slack_ms: 5,
        ..LinkConfig::default()
    };
    let clock = transport.clock.clone();
    Link::new(transport, clock, config)
}

/// A robot that never answers, behind the longest waits a team file allows (5 s
/// of slack, 10 s of stall wait, 10 retries), and a stop asked at 3 s.
fn silent_link_at_the_ceilings(cancel: Option<Arc<AtomicBool>>) -> Link<Scripted> {
    let mut link = link(&[]);
    link.config = LinkConfig {
        retries: 10,
        reply_slack_ms: 5_000,
        min_reply_slack_ms: 5_000,
        stall_wait_ms: 10_000,
        ..link.config
    };
    if let Some(flag) = &cancel {
        link.transport.cancel_at = Some((Time::from_millis(3_000), flag.clone()));
    }
    link.set_cancel(cancel);
    link
}

#[test]
fn a_cancel_ends_a_wait_within_a_slice_whatever_the_time_outs() {
    let mut uncancelled = silent_link_at_the_ceilings(None);
    let error = uncancelled
        .transact(&Command::Versions)
        .expect_err("silence");
    assert!(matches!(error, KheperaError::Timeout { .. }), "{error}");
    // The premise: uncancelled, the waits run for minutes.
    assert!(
        uncancelled.now() > Time::from_millis(60_000),
        "{:?}",
        uncancelled.now()
    );

    let flag = Arc::new(AtomicBool::new(false));
    let mut link = silent_link_at_the_ceilings(Some(flag));
    let error = link.transact(&Command::Versions).expect_err("cancelled");
    assert!(matches!(error, KheperaError::Cancelled), "{error}");
    assert!(
        link.now() <= Time::from_millis(3_000) + CANCEL_SLICE,
        "ended at {:?}",
        link.now()
    );
}

#[test]
fn a_deadline_bounds_every_wait() {
    let mut link = silent_link_at_the_ceilings(None);
    link.set_deadline(Some(Time::from_millis(1_000)));
    let error = link.transact(&Command::SetSpeed { left: 0, right: 0 });
    assert!(matches!(error, Err(KheperaError::OutOfTime)), "{error:?}");
    assert_eq!(link.now(), Time::from_millis(1_000));
}

#[test]
fn a_reply_in_an_unknown_shape_names_the_command_and_the_line() {
    let mut link = link(&["b,5.02\r\n", "b,5.02\r\n"]);
    let error = link.transact(&Command::Versions).expect_err("a short b");
    let text = error.to_string();
    assert!(
        matches!(error, KheperaError::Garbled { attempts: 2, .. }),
        "{text}"
    );
    assert!(
        text.contains("reply to B") && text.contains("\"b,5.02\""),
        "{text}"
    );
    assert_eq!(link.stats.garbled, 2);
}

#[test]
fn a_pause_waits_on_the_transport_s_clock_and_loses_nothing_that_arrives() {
    // A stray line waiting when the pause starts: the next transaction must see the
    // line as it would have without the pause.
    let stray = |paused: bool| {
        let mut link = link(&["h,3,4\r\n"]);
        link.transport.ready.extend_from_slice(b"h,1,2\r\n");
        if paused {
            link.pause(Span::from_millis(100)).expect("a pause");
            assert_eq!(link.now(), Time::from_millis(100));
            assert!(link.transport.ready.is_empty(), "read during the pause");
        }
        let reply = link.transact(&Command::ReadPosition).expect("H");
        (reply, link.stats.stale_lines)
    };
    assert_eq!(stray(true), stray(false));
    // Nothing waiting: the pause is its span on the clock, and nothing is written.
    let mut link = link(&[]);
    link.pause(Span::from_millis(250)).expect("a pause");
    assert_eq!(link.now(), Time::from_millis(250));
    assert!(written(&link).is_empty());
}

#[test]
fn a_banner_mid_command_is_a_reset_and_its_tail_is_not_a_reply() {
    let mut link = link(&[
        "ROM of minirobot KHEPERA, Edoardo Franzi K-Team S.A. October 22, 1998 Rev. 5.01\r\nSerial Communication Protocol\r\n",
        "h,1,2\r\n",
    ]);
    let error = link.transact(&Command::ReadPosition).expect_err("a reset");
    assert!(matches!(error, KheperaError::RobotReset { .. }), "{error}");
    assert_eq!(link.stats.resets, 1);
    assert_eq!(
        link.transact(&Command::ReadPosition).expect("H"),
        Reply::Position { left: 1, right: 2 }
    );
}

#[test]
fn a_banner_without_its_first_line_is_still_a_reset() {
    let mut link = link(&["Serial Communication Protocol\r\n", "h,1,2\r\n"]);
    let error = link.transact(&Command::ReadPosition).expect_err("a reset");
    assert!(matches!(error, KheperaError::RobotReset { .. }), "{error}");
}

#[test]
fn a_banner_that_comes_while_a_retry_drains_is_a_reset_not_a_clean_answer() {
    // H gets no answer; the banner comes after its time-out, during the quiet wait
    // before the retry, whose answer would otherwise be taken as good.
    let mut link = link(&["", "h,0,0\r\n"]);
    let timeout = link
        .config
        .wire_time(2 + Command::ReadPosition.longest_reply_len())
        + Span::from_millis(link.config.reply_slack_ms as i64);
    link.transport.late = Some((
        timeout + Span::from_millis(2),
        "ROM of minirobot KHEPERA, Edoardo Franzi K-Team S.A. October 22, 1998 Rev. 5.01\r\n",
    ));
    let error = link.transact(&Command::ReadPosition).expect_err("a reset");
    assert!(matches!(error, KheperaError::RobotReset { .. }), "{error}");
    assert_eq!(link.stats.resets, 1);
}

#[test]
fn after_a_time_out_a_marker_keeps_the_late_reply_from_being_taken_for_the_retrys() {
    // H gets no answer in time; the marker B brings the late h (older counters)
    // and then its b; the retry's own answer is the one returned.
    let mut link = link(&["", "h,1,1\r\nb,5.02,5.01\r\n", "h,2,2\r\n"]);
    assert_eq!(
        link.transact(&Command::ReadPosition).expect("H"),
        Reply::Position { left: 2, right: 2 }
    );
    let sent = written(&link);
    assert_eq!(sent, "H\nB\nH\n");
    let stats = link.stats;
    assert_eq!(
        (
            stats.timeouts,
            stats.late_replies,
            stats.stale_lines,
            stats.retries
        ),
        (1, 1, 1, 1)
    );
    assert_eq!(stats.dropped_replies(), 0);
}

#[test]
fn a_late_answer_to_a_command_that_acted_ends_the_transaction() {
    // D is carried out when it arrives; only its answer stalled. Sending it again
    // would cost one more reply that may stall the robot again.
    let mut speed = link(&["", "d\r\nb,5.02,5.01\r\n", "d\r\n"]);
    assert_eq!(
        speed
            .transact(&Command::SetSpeed { left: 5, right: 5 })
            .expect("D"),
        Reply::Ack(b'd')
    );
    let sent = written(&speed);
    assert_eq!(sent, "D,5,5\nB\n");
    assert_eq!(speed.stats.late_answers_kept, 1);
    assert_eq!(speed.stats.retries, 0, "D was not sent again");
    assert_eq!((speed.stats.timeouts, speed.stats.late_replies), (1, 1));
    // A radio read keeps its frame the same way, rather than lose it to a retry.
    let mut radio = link(&[
        "",
        "t,4,r,1,16,17,6,145,212,42,14,226,247,171,71,0,128,1,0,135,179\r\nb,5.02,5.01\r\n",
    ]);
    let reply = radio
        .transact(&Command::Radio(RadioCommand::Read))
        .expect("T,4,R");
    assert!(matches!(reply, Reply::Radio(_)), "{reply:?}");
    assert_eq!(radio.stats.late_answers_kept, 1);
    // A reading is asked again (the test above): its caller stamps it on return.
    assert!(!late_answer_counts(&Command::ReadPosition));
    assert!(late_answer_counts(&Command::Camera(
        CameraCommand::Image4Bit
    )));
}

/// A 4-bit image reply, as the robot sends it.
fn image_reply(trailer: &str) -> &'static str {
    let reply = Reply::Camera(khepera_protocol::CameraReply::Image4Bit([51; 32])).encode();
    let text = String::from_utf8(reply).expect("ASCII") + trailer;
    Box::leak(text.into_boxed_str())
}

#[test]
fn the_reading_returned_is_dated_by_the_attempt_that_it_answers() {
    let camera = Command::Camera(CameraCommand::Image4Bit);
    // The first reply lost (the marker answered in its place): the image is the
    // retry's, taken when the retry came (the third write, after the marker).
    let mut lost = link(&["", "b,5.02,5.01\r\n", image_reply("")]);
    lost.transact(&camera).expect("the retry's image");
    let writes = lost.transport.writes_at.clone();
    assert_eq!(written(&lost), "T,2,M\nB\nT,2,M\n");
    assert!(writes[2] > writes[0]);
    assert_eq!(lost.last_answer_written_at(), Some(writes[2]));
    // A garbled first reply: the same.
    let mut garbled = link(&["t,2,m,5#\r\n", image_reply("")]);
    garbled.transact(&camera).expect("the retry's image");
    let writes = garbled.transport.writes_at.clone();
    assert_eq!(writes.len(), 2);
    assert!(writes[1] > writes[0]);
    assert_eq!(garbled.last_answer_written_at(), Some(writes[1]));
    // A stalled reply, kept: it answers the first attempt, whose image it is.
    let mut stalled = link(&["", image_reply("b,5.02,5.01\r\n")]);
    stalled.transact(&camera).expect("the late image");
    assert_eq!(stalled.stats.late_answers_kept, 1);
    let first = stalled.transport.writes_at[0];
    assert!(stalled.now() > first);
    assert_eq!(stalled.last_answer_written_at(), Some(first));
    // A transaction that fails dates nothing.
    let mut silent = link(&[]);
    silent.transact(&camera).expect_err("no reply");
    assert_eq!(silent.last_answer_written_at(), None);
}

#[test]
fn a_transaction_s_settles_mark_with_b_then_e_then_k() {
    // Nothing answers: every settle sends its two markers, B the first time and E
    // the second, so the second cannot take the first's late `b` for its own.
    let mut link = link(&[]);
    link.config.retries = 2;
    link.transact(&Command::ReadPosition).expect_err("no reply");
    assert_eq!(written(&link), "H\nB\nB\nH\nE\nE\nH\n");
    // Three settles, three letters; one that reads the speed skips its own.
    let mut three = self::link(&[]);
    three.config.retries = 3;
    three
        .transact(&Command::ReadPosition)
        .expect_err("no reply");
    assert_eq!(written(&three), "H\nB\nB\nH\nE\nE\nH\nK\nK\nH\n");
    let mut speed = self::link(&[]);
    speed.config.retries = 3;
    speed.transact(&Command::ReadSpeed).expect_err("no reply");
    assert_eq!(written(&speed), "E\nB\nB\nE\nK\nK\nE\nN\nN\nE\n");
}

#[test]
fn a_late_b_is_not_taken_for_the_second_settle_s_marker() {
    // H's reply and the first settle's markers come 1.8 s late, during the second
    // settle (the first gave up at 1.2 s): only the second's own marker (E) ends
    // it, and the retry's reply is the third H's, not the second's.
    let mut link = link(&["", "", "", "", "", "", "h,3,3\r\n"]);
    link.config.retries = 2;
    link.transport.late = Some((
        Span::from_millis(1800),
        "h,1,1\r\nb,5.02,5.01\r\nb,5.02,5.01\r\nh,2,2\r\ne,0,0\r\n",
    ));
    assert_eq!(
        link.transact(&Command::ReadPosition).expect("H"),
        Reply::Position { left: 3, right: 3 }
    );
    assert_eq!(written(&link), "H\nB\nB\nH\nE\nE\nH\n");
}

#[test]
fn a_dropped_reply_costs_a_marker_round_trip_and_is_counted_as_dropped() {
    let mut link = link(&["", "b,5.02,5.01\r\n", "h,2,2\r\n"]);
    assert_eq!(
        link.transact(&Command::ReadPosition).expect("H"),
        Reply::Position { left: 2, right: 2 }
    );
    assert_eq!((link.stats.dropped_replies(), link.stats.failed), (1, 0));
}

#[test]
fn a_transaction_that_fails_every_attempt_is_counted_and_a_resync_clears_the_line() {
    let mut link = link(&["", "", "", "", "h,9,9\r\n"]);
    link.transport.late = None;
    let error = link.transact(&Command::ReadPosition).expect_err("no reply");
    assert!(matches!(error, KheperaError::Timeout { .. }), "{error}");
    assert_eq!((link.stats.failed, link.stats.timeouts), (1, 2));
    // What comes after the failure is thrown away before the next command.
    link.transport.ready.extend_from_slice(b"h,9,9\r\n");
    assert!(!link.discard_in_flight().expect("drains"));
    assert_eq!(link.stats.resyncs, 1);
    assert!(link.transport.ready.is_empty());
}

#[test]
fn an_out_of_range_command_is_refused_before_the_wire() {
    let mut link = link(&["i,3\r\n"]);
    let error = link
        .transact(&Command::ReadAdc { channel: 9 })
        .expect_err("channel 9");
    assert!(
        matches!(error, KheperaError::InvalidCommand { .. }),
        "{error}"
    );
    assert!(error.to_string().contains("I,9"), "{error}");
    assert!(link.transport.written.is_empty());
    assert_eq!(link.stats.transactions, 0);
}

#[test]
fn a_reply_glued_to_a_cut_short_line_is_still_taken() {
    // The first H's reply loses its second half and its line end; the marker's
    // answer runs into it, then the retry's reply into a cut-short marker answer.
    let mut link = link(&["h,12", "b,5.02,5.01\r\n", "b,5.0h,7,8\r\n"]);
    assert_eq!(
        link.transact(&Command::ReadPosition).expect("H"),
        Reply::Position { left: 7, right: 8 }
    );
    assert_eq!(link.stats.partial_lines, 1);
    // A tail that answers something else is not taken for the reply.
    assert_eq!(
        salvage(b"h,1,2b,5.02,5.01", |r| matches!(r, Reply::Position { .. })),
        None
    );
    assert_eq!(
        salvage(b"b,5.0d", |r| matches!(r, Reply::Ack(b'd'))),
        Some(Reply::Ack(b'd'))
    );
}

#[test]
fn a_marker_whose_answer_is_lost_is_sent_again() {
    // H gets no answer, nor does the first B (lost on the way); the second B is
    // answered, so the retry goes out without waiting out the stall time.
    let mut link = link(&["", "", "b,5.02,5.01\r\n", "h,2,2\r\n"]);
    assert_eq!(
        link.transact(&Command::ReadPosition).expect("H"),
        Reply::Position { left: 2, right: 2 }
    );
    let sent = written(&link);
    assert_eq!(sent, "H\nB\nB\nH\n");
    let stats = link.stats;
    assert_eq!((stats.transactions, stats.retries), (1, 1));
    assert_eq!((stats.late_replies, stats.dropped_replies()), (0, 1));
}

#[test]
fn a_robot_that_answers_at_once_gets_a_shorter_time_out() {
    let mut replies = vec!["h,1,1\r\n"; 6];
    replies.push("d\r\n");
    let mut link = link(&replies);
    link.config.reply_slack_ms = 200;
    link.config.min_reply_slack_ms = 10;
    let read = Command::ReadPosition;
    let configured = link.reply_timeout(&read).expect("H encodes");
    for _ in 0..6 {
        link.transact(&read).expect("H");
    }
    let learnt = link.reply_timeout(&read).expect("H encodes");
    // Answers within microseconds: the floor, 190 ms less than the configured slack.
    assert_eq!(configured - learnt, Span::from_millis(190));
    // D has not answered yet: it keeps the configured slack.
    let wheels = Command::SetSpeed { left: 1, right: 1 };
    let before = link.reply_timeout(&wheels).expect("D encodes");
    assert_eq!(
        before - link.config.wire_time(6 + wheels.longest_reply_len()),
        Span::from_millis(200)
    );
}

#[test]
fn a_reply_that_comes_after_a_learnt_time_out_lengthens_it() {
    let mut link = link(&["h,1,1\r\n"; 5]);
    link.config.baud = 115_200;
    link.config.reply_slack_ms = 200;
    link.config.min_reply_slack_ms = 10;
    let read = Command::ReadPosition;
    for _ in 0..5 {
        link.transact(&read).expect("H");
    }
    let short = link.reply_timeout(&read).expect("H encodes");
    // The next H answers 60 ms late: after its time-out, while the marker (whose
    // own time-out is still the configured 200 ms) waits.
    link.transport.first_write = None;
    link.transport.late = Some((Span::from_millis(60), "h,1,1\r\nb,5.02,5.01\r\n"));
    link.transport.replies = ["", "", "h,2,2\r\n"].into_iter().collect();
    assert_eq!(
        link.transact(&read).expect("H"),
        Reply::Position { left: 2, right: 2 }
    );
    let longer = link.reply_timeout(&read).expect("H encodes");
    assert!(
        longer > short + Span::from_millis(40),
        "{short:?} -> {longer:?}"
    );
}

#[test]
fn a_stalled_robot_is_sent_two_markers_and_waited_for() {
    // H's reply and both markers' answers come 60 ms late, far past the time-outs
    // (13 ms at 115200 baud): no more markers pile up behind the stall.
    let mut link = link(&[]);
    link.config.baud = 115_200;
    link.config.stall_wait_ms = 400;
    link.transport.late = Some((
        Span::from_millis(60),
        "h,1,1\r\nb,5.02,5.01\r\nb,5.02,5.01\r\n",
    ));
    link.transport.replies = ["", "", "", "h,2,2\r\n"].into_iter().collect();
    assert_eq!(
        link.transact(&Command::ReadPosition).expect("H"),
        Reply::Position { left: 2, right: 2 }
    );
    let sent = written(&link);
    assert_eq!(sent, "H\nB\nB\nH\n");
    assert_eq!(link.stats.late_replies, 1);
}

#[test]
fn bringing_a_link_back_waits_for_a_stalled_robot_with_one_marker() {
    let mut stalled = link(&[""]);
    stalled.config.stall_wait_ms = 300;
    stalled.transport.late = Some((Span::from_millis(80), "b,5.02,5.01\r\n"));
    assert!(matches!(
        stalled
            .await_robot()
            .expect("answers within the stall wait"),
        Reply::Versions { .. }
    ));
    assert_eq!(stalled.transport.written, b"B\n");
    // One that stays silent fails after the wait, still with one marker.
    let mut silent = link(&[""]);
    silent.config.stall_wait_ms = 20;
    assert!(matches!(
        silent.await_robot(),
        Err(KheperaError::Timeout { .. })
    ));
    assert_eq!(silent.transport.written, b"B\n");
    assert_eq!(silent.stats.failed, 1);
}

/// A link whose robot never answers the marker, so each retry waits out the stall
/// time (none here) and then a whole time-out of quiet.
fn unanswered_link() -> Link<Scripted> {
    let mut link = link(&[]);
    link.config.stall_wait_ms = 0;
    // Time-outs long enough that a late reply lands well inside the quiet wait.
    link.config.reply_slack_ms = 100;
    link
}

#[test]
fn a_reply_that_never_comes_is_counted_as_dropped_not_late() {
    let mut link = unanswered_link();
    let error = link.transact(&Command::ReadPosition).expect_err("no reply");
    assert!(matches!(error, KheperaError::Timeout { .. }), "{error}");
    assert_eq!(
        (
            link.stats.timeouts,
            link.stats.late_replies,
            link.stats.dropped_replies()
        ),
        (2, 0, 2)
    );
}

#[test]
fn a_reply_late_past_the_markers_wait_is_counted_late() {
    // The late h comes after the marker was given up, in the quiet wait before the
    // retry (or, on a slow machine, just before: counted late either way).
    let mut link = unanswered_link();
    let timeout = link
        .config
        .wire_time(2 + Command::ReadPosition.longest_reply_len())
        + Span::from_millis(link.config.reply_slack_ms as i64);
    link.transport.late = Some((Span::from_micros(timeout.as_micros() * 5 / 2), "h,1,1\r\n"));
    let error = link.transact(&Command::ReadPosition).expect_err("no reply");
    assert!(matches!(error, KheperaError::Timeout { .. }), "{error}");
    assert_eq!((link.stats.timeouts, link.stats.late_replies), (2, 1));
    // The late h was not taken for the retry's answer, nor left on the line.
    assert!(link.pending.is_empty() && link.transport.ready.is_empty());
}

#[test]
fn the_wire_time_is_eleven_bits_a_character_at_the_baud_rate() {
    // Every time-out is built on it: 96 characters at 9600 baud take 0.11 s.
    let wire = LinkConfig::default().wire_time(96);
    assert!((wire.as_secs_f64() - 0.11).abs() < 1e-9, "{wire:?}");
}

const BANNER: &str =
    "ROM of minirobot KHEPERA, Edoardo Franzi K-Team S.A. October 22, 1998 Rev. 5.01\r\n";

#[test]
fn a_drain_counts_what_it_threw_away_and_says_whether_a_banner_went_by() {
    let mut link = link(&[]);
    // Replies longer than the banner's first words, but not them.
    link.transport
        .ready
        .extend_from_slice(b"h,1,2\r\nb,5.02,5.01\r\n");
    assert_eq!(
        link.drain_boot(Span::from_millis(50)).expect("drains"),
        (20, false)
    );
    // The banner's first words split across two reads (256 bytes each).
    let noise = [b'.'; 250];
    link.transport.ready.extend_from_slice(&noise);
    link.transport.ready.extend_from_slice(BANNER.as_bytes());
    assert_eq!(
        link.drain_boot(Span::from_millis(50)).expect("drains"),
        (250 + BANNER.len(), true)
    );
    link.transport.ready.extend_from_slice(b"h,1,2\r\n");
    assert_eq!(
        link.drain_boot(Span::from_millis(50)).expect("drains"),
        (7, false)
    );
    // A resync that meets a banner says the robot reset.
    link.transport.ready.extend_from_slice(BANNER.as_bytes());
    assert!(link.discard_in_flight().expect("drains"));
}

#[test]
fn a_reply_cut_short_at_the_time_out_is_counted_as_partial() {
    let mut link = link(&["h,1"]);
    let error = link
        .transact_once(&Command::ReadPosition)
        .expect_err("no line end");
    assert!(matches!(error, KheperaError::Timeout { .. }), "{error}");
    assert_eq!((link.stats.timeouts, link.stats.partial_lines), (1, 1));
}

#[test]
fn a_line_that_never_ends_is_thrown_away_as_too_long() {
    // Cut once it passes the limit, wherever the reads fall (here not on it).
    let mut link = link(&[String::leak("x".repeat(100))]);
    link.pending = vec![b'x'; MAX_LINE_LEN - 24];
    let error = link
        .transact_once(&Command::ReadPosition)
        .expect_err("too long");
    assert!(matches!(error, KheperaError::LineTooLong { .. }), "{error}");
    assert_eq!(link.stats.garbled, 1);
}

#[test]
fn a_command_damaged_on_the_way_in_is_sent_again() {
    let mut link = link(&["Command not found\r\n", "h,1,2\r\n"]);
    assert_eq!(
        link.transact(&Command::ReadPosition).expect("H"),
        Reply::Position { left: 1, right: 2 }
    );
    assert_eq!((link.stats.not_found, link.stats.retries), (1, 1));
}

/// A port whose writes or reads fail with `kind`; a write that succeeds brings
/// nothing back.
struct Failing {
    kind: std::io::ErrorKind,
    when_writing: bool,
}

impl Transport for Failing {
    fn write_all(&mut self, _: &[u8]) -> std::io::Result<()> {
        if self.when_writing {
            return Err(self.kind.into());
        }
        Ok(())
    }

    fn read_timeout(&mut self, _: &mut [u8], _: Span) -> std::io::Result<usize> {
        if self.when_writing {
            return Ok(0);
        }
        Err(self.kind.into())
    }

    fn discard_input(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

#[test]
fn a_port_that_is_gone_is_a_disconnect_and_other_failures_are_io_errors() {
    // The loop ends a run at once on a disconnect, so the two must not be confused.
    use std::io::ErrorKind::{BrokenPipe, PermissionDenied};
    for when_writing in [true, false] {
        for (kind, gone) in [(BrokenPipe, true), (PermissionDenied, false)] {
            let mut link = Link::new(
                Failing { kind, when_writing },
                crate::transport::SharedClock::new(),
                LinkConfig::default(),
            );
            let error = link
                .transact_once(&Command::ReadPosition)
                .expect_err("fails");
            let disconnected = matches!(error, KheperaError::Disconnected);
            let io = matches!(error, KheperaError::Io(_));
            assert!(
                (disconnected, io) == (gone, !gone),
                "{kind:?} writing {when_writing}: {error}"
            );
            if when_writing {
                assert!(link.write_raw(b"\n").is_err(), "{kind:?}");
            }
        }
    }
}

#[test]
fn sent_text_returns_the_lines_that_come_back_until_the_line_goes_quiet() {
    // Blank lines and a run-on line without an end are not lines of the answer.
    let answer = String::leak(format!(
        "\r\nrestarting\r\n\r\nready\r\n{}",
        "x".repeat(MAX_LINE_LEN + 76)
    ));
    let mut link = link(&[answer]);
    let lines = link
        .send_text(b"restart\n", Span::from_millis(5), Span::from_millis(500))
        .expect("sent");
    assert_eq!(lines, ["restarting", "ready"]);
    assert_eq!(link.transport.written, b"restart\n");
    assert_eq!(
        (link.stats.bytes_sent, link.stats.bytes_received),
        (8, answer.len() as u64)
    );
}

#[test]
fn a_left_over_answer_to_another_command_is_skipped() {
    // A b still on the line from an earlier, timed-out B is not the answer to H.
    let mut link = link(&["b,5.02,5.01\r\nh,1,2\r\n"]);
    assert_eq!(
        link.transact_once(&Command::ReadPosition).expect("H"),
        Reply::Position { left: 1, right: 2 }
    );
    assert_eq!(link.stats.stale_lines, 1);
}
