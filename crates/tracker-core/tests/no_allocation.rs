//! A tracker step in a loop allocates nothing once its buffers have grown: two robots
//! that see the target and hear each other, so every step pairs a fix, plans and logs
//! events. Alone in its test binary, so the counting allocator sees only this test.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use tracker_core::bearing::PixelCalibration;
use tracker_core::geometry::{Point2, Pose};
use tracker_core::planning::Role;
use tracker_core::robot::{EncoderCounts, RadioPacket, Scan};
use tracker_core::time::{Span, Time};
use tracker_core::tracker::{RobotIdentity, RobotTracker, StepBuffers, StepInput, TrackerConfig};

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

// SAFETY: every call is passed on to the system allocator unchanged; the counter is a
// thread-local cell, which allocates nothing.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|n| n.set(n.get() + 1));
        // SAFETY: the caller's layout, as GlobalAlloc requires.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `alloc` above with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.with(|n| n.set(n.get() + 1));
        // SAFETY: as for `dealloc`, and `new_size` is the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static COUNTING: Counting = Counting;

fn allocations() -> u64 {
    ALLOCATIONS.with(Cell::get)
}

/// A scan with the target's 5-pixel blob where the linear lens images `alpha`.
fn scan_at(alpha: f64) -> Scan {
    let centre = PixelCalibration::default().pixel_at(alpha);
    let (lo, hi) = (centre - 2.5, centre + 2.5);
    let mut pixels = [60u8; 64];
    for (i, pixel) in pixels.iter_mut().enumerate() {
        let overlap = (hi.min(i as f64 + 1.0) - lo.max(i as f64)).clamp(0.0, 1.0);
        *pixel = (60.0 + 140.0 * overlap).round() as u8;
    }
    Scan(pixels)
}

#[test]
fn steps_with_reused_buffers_allocate_nothing() {
    // Robots 9 cm apart facing +y, the target 20 cm ahead of their midpoint.
    let target = Point2::new(0.0, 0.2);
    let robot = |id: u8, role, x: f64, mate: (u8, Role)| {
        let start = Pose::new(x, 0.0, std::f64::consts::FRAC_PI_2);
        let config = TrackerConfig::default()
            .check(RobotIdentity {
                id,
                role,
                start,
                teammates: vec![mate],
            })
            .expect("valid");
        let scan = scan_at(start.relative_bearing_to(&target));
        (RobotTracker::new(config), scan, StepBuffers::default())
    };
    let mut robots = [
        robot(1, Role::Left, -0.045, (2, Role::Right)),
        robot(2, Role::Right, 0.045, (1, Role::Left)),
    ];
    let mut inboxes = [None::<RadioPacket>; 2];
    let period = Span::from_millis(100);
    let mut fixes = 0;
    let mut before = 0;
    for cycle in 0..300_i64 {
        if cycle == 200 {
            before = allocations();
        }
        let time = Time::ZERO + period.times(cycle);
        for (index, (tracker, scan, buffers)) in robots.iter_mut().enumerate() {
            let inbox = inboxes[index].take();
            let output = tracker
                .step_with(
                    StepInput {
                        time,
                        encoders: EncoderCounts::default(),
                        scan,
                        radio: inbox.as_slice(),
                    },
                    std::mem::take(buffers),
                )
                .expect("step");
            // The reused vectors hold this step's fixes and events only.
            assert!(output.fixes.len() <= 1, "cycle {cycle}: {:?}", output.fixes);
            assert!(
                output.events.len() <= 4,
                "cycle {cycle}: {:?}",
                output.events
            );
            if cycle >= 200 {
                fixes += output.fixes.len();
            }
            inboxes[1 - index] = Some(RadioPacket {
                from: tracker.id(),
                payload: output.radio,
            });
            *buffers = output.into_buffers();
        }
    }
    let allocated = allocations() - before;
    assert!(fixes >= 150, "the pair must triangulate: {fixes} fixes");
    assert_eq!(allocated, 0, "allocations in 100 cycles of two robots");
}
