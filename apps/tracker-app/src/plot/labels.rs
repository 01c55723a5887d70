//! Places boxes of text clear of the data and of each other: a legend in the spot of the
//! plot that covers the fewest points drawn, and text labels beside their points, each
//! trying the eight directions around its point (nearest to its preferred one first) at
//! a few distances, and taking the place that covers the fewest points drawn.

/// A point in pixels (screen axes: y down).
pub type Px = (i32, i32);

/// A rectangle in pixels: left, top, width, height.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rect {
    pub x: i32,
    pub y: i32,
    pub w: i32,
    pub h: i32,
}

impl Rect {
    pub fn overlaps(&self, other: &Rect) -> bool {
        self.x < other.x + other.w
            && other.x < self.x + self.w
            && self.y < other.y + other.h
            && other.y < self.y + self.h
    }

    pub fn inside(&self, bounds: &Rect) -> bool {
        self.x >= bounds.x
            && self.y >= bounds.y
            && self.x + self.w <= bounds.x + bounds.w
            && self.y + self.h <= bounds.y + bounds.h
    }

    /// Whether `p` lies in the rectangle (its edges included).
    pub fn contains(&self, p: Px) -> bool {
        (self.x..=self.x + self.w).contains(&p.0) && (self.y..=self.y + self.h).contains(&p.1)
    }

    /// The rectangle `by` pixels wider on every side.
    pub fn grown(&self, by: i32) -> Rect {
        Rect {
            x: self.x - by,
            y: self.y - by,
            w: self.w + 2 * by,
            h: self.h + 2 * by,
        }
    }

    /// How many of `points` lie in the rectangle.
    pub fn count(&self, points: &[Px]) -> usize {
        points.iter().filter(|&&p| self.contains(p)).count()
    }
}

/// The points of each polyline and enough between them that no two in a row are more
/// than `step` pixels apart: what a box must keep clear of, lines as well as samples.
pub fn trace<'a>(paths: impl IntoIterator<Item = &'a [Px]>, step: f64) -> Vec<Px> {
    let step = step.max(0.5);
    let mut out: Vec<Px> = Vec::new();
    for path in paths {
        let mut previous: Option<Px> = None;
        for &p in path {
            if let Some(a) = previous {
                let (dx, dy) = (f64::from(p.0 - a.0), f64::from(p.1 - a.1));
                let pieces = (dx.hypot(dy) / step).ceil() as i32;
                for k in 1..pieces {
                    let f = f64::from(k) / f64::from(pieces);
                    out.push((a.0 + (f * dx).round() as i32, a.1 + (f * dy).round() as i32));
                }
            }
            if out.last() != Some(&p) {
                out.push(p);
            }
            previous = Some(p);
        }
    }
    out
}

/// Where a box goes and how many points it covers there.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Spot {
    pub rect: Rect,
    /// Points within the box or `clearance` of it.
    pub covered: usize,
}

/// Steps of the grid of places [`emptiest_spot`] tries besides the corners, the edges'
/// middles and the centre.
const GRID_STEPS: i32 = 16;

/// The spot for a box of `size` inside `bounds`, `inset` pixels in from its edges,
/// that has the fewest of `points` within `clearance` of it: the corners first (upper
/// right, upper left, lower right, lower left), then the middles of the edges, the
/// centre, and the places of a grid over the plot, the first of the emptiest kept.
pub fn emptiest_spot(
    size: (u32, u32),
    bounds: Rect,
    inset: i32,
    clearance: i32,
    points: &[Px],
) -> Spot {
    let (w, h) = (size.0 as i32, size.1 as i32);
    let (left, top) = (bounds.x + inset, bounds.y + inset);
    // A box larger than the room sits at the upper left.
    let right = (bounds.x + bounds.w - inset - w).max(left);
    let bottom = (bounds.y + bounds.h - inset - h).max(top);
    let at = |fx: i32, fy: i32| {
        (
            left + (right - left) * fx / GRID_STEPS,
            top + (bottom - top) * fy / GRID_STEPS,
        )
    };
    let (all, half) = (GRID_STEPS, GRID_STEPS / 2);
    let named = [
        (all, 0),
        (0, 0),
        (all, all),
        (0, all),
        (half, 0),
        (half, all),
        (all, half),
        (0, half),
        (half, half),
    ];
    let grid = (0..=all).flat_map(|fy| (0..=all).map(move |fx| (fx, fy)));
    let mut best: Option<Spot> = None;
    for (fx, fy) in named.into_iter().chain(grid) {
        let (x, y) = at(fx, fy);
        let rect = Rect { x, y, w, h };
        let covered = rect.grown(clearance).count(points);
        if best.is_none_or(|b| covered < b.covered) {
            best = Some(Spot { rect, covered });
            if covered == 0 {
                break;
            }
        }
    }
    best.expect("at least the corners are tried")
}

/// A label to place: the point it names, its text's size, and the direction it would
/// rather go (screen axes: y down), for example away from the drawing's centre.
#[derive(Debug, Clone, Copy)]
pub struct Label {
    pub anchor: (i32, i32),
    pub size: (u32, u32),
    pub preferred: (f64, f64),
}

impl Label {
    /// The label's box with its text's top left corner at `offset` from its anchor: a
    /// little wider than the text, as estimated sizes can be short by a glyph's side
    /// bearings.
    pub fn boxed(&self, offset: (i32, i32)) -> Rect {
        Rect {
            x: self.anchor.0 + offset.0 - PAD,
            y: self.anchor.1 + offset.1 - PAD,
            w: self.size.0 as i32 + 2 * PAD,
            h: self.size.1 as i32 + 2 * PAD,
        }
    }
}

/// Gap between a point and its label, in pixels.
const GAP: i32 = 8;
/// Room kept around each label's text, in pixels.
const PAD: i32 = 4;

/// The top-left corner of each label's box, relative to its anchor, inside `bounds`
/// and clear of `obstacles` and of each other where there is room, covering the
/// fewest of `points` (the data drawn; the first such place in the candidates' order).
/// Labels are placed in order; one that fits nowhere goes in its preferred direction
/// regardless.
pub fn place(labels: &[Label], bounds: Rect, obstacles: &[Rect], points: &[Px]) -> Vec<(i32, i32)> {
    let mut taken: Vec<Rect> = obstacles.to_vec();
    labels
        .iter()
        .map(|label| {
            let candidates = candidates(label);
            let boxed = |offset: (i32, i32)| label.boxed(offset);
            let chosen = candidates
                .iter()
                .copied()
                .filter(|&offset| {
                    let rect = boxed(offset);
                    rect.inside(&bounds) && !taken.iter().any(|t| t.overlaps(&rect))
                })
                .min_by_key(|&offset| boxed(offset).count(points))
                .or_else(|| {
                    candidates
                        .iter()
                        .copied()
                        .find(|&offset| boxed(offset).inside(&bounds))
                })
                .unwrap_or(candidates[0]);
            taken.push(boxed(chosen));
            chosen
        })
        .collect()
}

/// Distances a label tries in each direction: beside its point, then up to five half
/// lines farther out (farther, a label comes to name something else).
const LEVELS: i32 = 6;

/// Offsets of the label's box in the eight directions, the directions nearest the
/// preferred one first; then the same farther out, level by level.
fn candidates(label: &Label) -> Vec<(i32, i32)> {
    let (w, h) = (label.size.0 as i32, label.size.1 as i32);
    let mut directions: Vec<(i32, i32)> = (0..8)
        .map(|k| {
            let angle = f64::from(k) * std::f64::consts::FRAC_PI_4;
            (angle.cos().round() as i32, angle.sin().round() as i32)
        })
        .collect();
    let (px, py) = label.preferred;
    let norm = px.hypot(py).max(1e-12);
    let alignment = |d: &(i32, i32)| {
        let length = f64::from(d.0).hypot(f64::from(d.1));
        (f64::from(d.0) * px + f64::from(d.1) * py) / (norm * length)
    };
    directions.sort_by(|a, b| alignment(b).total_cmp(&alignment(a)));
    // Half a line: a label moved out by a level steps over a path or two.
    let step = h / 2 + 1;
    (0..LEVELS)
        .flat_map(|level: i32| {
            directions.iter().map(move |&(dx, dy)| {
                // The box's edge or corner facing the point sits GAP away from it;
                // further levels move it out by half lines in its direction.
                let out = GAP + level * step;
                let x = match dx.signum() {
                    1 => out,
                    -1 => -out - w,
                    _ => -w / 2,
                };
                let y = match dy.signum() {
                    1 => out,
                    -1 => -out - h,
                    _ => -h / 2,
                };
                (x, y)
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const BOUNDS: Rect = Rect {
        x: 0,
        y: 0,
        w: 1000,
        h: 800,
    };

    fn rects(labels: &[Label], offsets: &[(i32, i32)]) -> Vec<Rect> {
        labels
            .iter()
            .zip(offsets)
            .map(|(l, o)| Rect {
                x: l.anchor.0 + o.0,
                y: l.anchor.1 + o.1,
                w: l.size.0 as i32,
                h: l.size.1 as i32,
            })
            .collect()
    }

    #[test]
    fn labels_at_one_point_do_not_collide() {
        // A circling target passes the same place at several events.
        let labels: Vec<Label> = (0..6)
            .map(|_| Label {
                anchor: (500, 400),
                size: (120, 34),
                preferred: (1.0, 0.0),
            })
            .collect();
        let placed = rects(&labels, &place(&labels, BOUNDS, &[], &[]));
        for (i, a) in placed.iter().enumerate() {
            assert!(a.inside(&BOUNDS), "{a:?}");
            for b in &placed[i + 1..] {
                assert!(!a.overlaps(b), "{a:?} and {b:?}");
            }
        }
    }

    #[test]
    fn a_label_goes_its_preferred_way_and_stays_inside() {
        let free = Label {
            anchor: (500, 400),
            size: (100, 30),
            preferred: (1.0, 0.0),
        };
        let offset = place(&[free], BOUNDS, &[], &[])[0];
        assert_eq!(offset, (GAP, -15), "to the right, centred on the point");
        // Near the right edge the preferred side does not fit: it goes inside.
        let edge = Label {
            anchor: (980, 400),
            ..free
        };
        let rect = rects(&[edge], &place(&[edge], BOUNDS, &[], &[]))[0];
        assert!(rect.inside(&BOUNDS), "{rect:?}");
        assert!(rect.x + rect.w <= edge.anchor.0, "left of the point");
    }

    #[test]
    fn a_label_keeps_clear_of_an_obstacle() {
        let label = Label {
            anchor: (500, 400),
            size: (100, 30),
            preferred: (1.0, 0.0),
        };
        let obstacle = Rect {
            x: 505,
            y: 300,
            w: 20,
            h: 200,
        };
        let rect = rects(&[label], &place(&[label], BOUNDS, &[obstacle], &[]))[0];
        assert!(!rect.overlaps(&obstacle), "{rect:?}");
        assert!(rect.inside(&BOUNDS));
    }

    #[test]
    fn a_label_that_fits_nowhere_still_gets_a_place() {
        let huge = Label {
            anchor: (500, 400),
            size: (2000, 30),
            preferred: (0.0, -1.0),
        };
        assert_eq!(
            place(&[huge], BOUNDS, &[], &[])[0],
            (-1000, -GAP - 30),
            "above"
        );
    }

    #[test]
    fn a_label_steps_off_the_data_beside_its_point() {
        // A horizontal path through the point and a vertical one just right of it:
        // to the right and above or below, the label would sit on one of them.
        let across: Vec<Px> = (0..1000).map(|x| (x, 400)).collect();
        let down: Vec<Px> = (0..800).map(|y| (520, y)).collect();
        let points: Vec<Px> = across.iter().chain(&down).copied().collect();
        let label = Label {
            anchor: (500, 400),
            size: (100, 30),
            preferred: (1.0, 0.0),
        };
        let rect = rects(&[label], &place(&[label], BOUNDS, &[], &points))[0];
        assert_eq!(rect.grown(PAD).count(&points), 0, "{rect:?}");
        assert!(rect.inside(&BOUNDS));
        // Without the data it goes its preferred way, onto both paths.
        let free = rects(&[label], &place(&[label], BOUNDS, &[], &[]))[0];
        assert!(free.count(&points) > 0, "{free:?}");
    }

    #[test]
    fn trace_fills_the_lines_between_points() {
        let points = trace([[(0, 0), (10, 0), (10, 7)].as_slice()], 3.0);
        assert_eq!(points.first(), Some(&(0, 0)));
        assert_eq!(points.last(), Some(&(10, 7)));
        for pair in points.windows(2) {
            let (dx, dy) = (pair[1].0 - pair[0].0, pair[1].1 - pair[0].1);
            assert!(f64::from(dx).hypot(f64::from(dy)) <= 3.0, "{pair:?}");
        }
        // A box between the samples, on the line, is not empty.
        let middle = Rect {
            x: 4,
            y: -1,
            w: 2,
            h: 2,
        };
        assert!(middle.count(&points) > 0);
    }

    /// A block of points filling the box `(x0, y0)`-`(x1, y1)`, one every 5 pixels.
    fn block(x0: i32, y0: i32, x1: i32, y1: i32) -> Vec<Px> {
        (y0..y1)
            .step_by(5)
            .flat_map(|y| (x0..x1).step_by(5).map(move |x| (x, y)))
            .collect()
    }

    #[test]
    fn the_legend_goes_to_the_upper_right_when_it_is_free() {
        let spot = emptiest_spot((200, 100), BOUNDS, 5, 4, &block(0, 700, 1000, 800));
        assert_eq!(spot.covered, 0);
        assert_eq!((spot.rect.x, spot.rect.y), (1000 - 5 - 200, 5));
    }

    #[test]
    fn data_filling_one_corner_sends_the_legend_to_another() {
        // The upper right quarter full: the upper left is the next corner tried.
        let points = block(500, 0, 1000, 400);
        let spot = emptiest_spot((200, 100), BOUNDS, 5, 4, &points);
        assert_eq!(spot.covered, 0);
        assert_eq!((spot.rect.x, spot.rect.y), (5, 5), "upper left");
        // Both upper corners full: a lower one.
        let points = block(0, 0, 1000, 400);
        let spot = emptiest_spot((200, 100), BOUNDS, 5, 4, &points);
        assert_eq!(spot.covered, 0);
        assert_eq!((spot.rect.x, spot.rect.y), (1000 - 5 - 200, 800 - 5 - 100));
    }

    #[test]
    fn the_legend_finds_a_hole_in_the_middle() {
        // Everything full but a hole in the middle, off the named spots.
        let points: Vec<Px> = block(0, 0, 1000, 800)
            .into_iter()
            .filter(|&(x, y)| !((560..820).contains(&x) && (200..360).contains(&y)))
            .collect();
        let spot = emptiest_spot((200, 100), BOUNDS, 5, 4, &points);
        assert_eq!(spot.covered, 0, "{spot:?}");
        assert!(spot.rect.x >= 560 && spot.rect.x + 200 <= 820, "{spot:?}");
    }

    #[test]
    fn with_no_free_spot_the_legend_covers_the_fewest_points() {
        // Points everywhere, fewer of them in the lower left quarter.
        let mut points = block(0, 0, 1000, 800);
        points.retain(|&(x, y)| x >= 500 || y < 400 || (x + y) % 2 == 0);
        let spot = emptiest_spot((200, 100), BOUNDS, 5, 4, &points);
        assert!(spot.covered > 0);
        assert!(spot.rect.x + 200 <= 500 && spot.rect.y >= 400, "{spot:?}");
        let mut fewest = usize::MAX;
        for y in (5..=695).step_by(5) {
            for x in (5..=795).step_by(5) {
                let rect = Rect {
                    x,
                    y,
                    w: 200,
                    h: 100,
                };
                fewest = fewest.min(rect.grown(4).count(&points));
            }
        }
        // The grid of places it tries finds a box within a few points of the best.
        assert!(
            spot.covered <= fewest + fewest / 4,
            "{} against {fewest}",
            spot.covered
        );
    }
}
