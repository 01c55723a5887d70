//! Places text labels beside their points so that they stay inside the plot and clear
//! of each other: each label tries the eight directions around its point, nearest to
//! its preferred one first, then the same stacked farther out.

/// A rectangle in pixels: left, top, width, height.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rect {
    pub x: i32,
    pub y: i32,
    pub w: i32,
    pub h: i32,
}

impl Rect {
    fn overlaps(&self, other: &Rect) -> bool {
        self.x < other.x + other.w
            && other.x < self.x + self.w
            && self.y < other.y + other.h
            && other.y < self.y + self.h
    }

    fn inside(&self, bounds: &Rect) -> bool {
        self.x >= bounds.x
            && self.y >= bounds.y
            && self.x + self.w <= bounds.x + bounds.w
            && self.y + self.h <= bounds.y + bounds.h
    }
}

/// A label to place: the point it names, its text's size, and the direction it would
/// rather go (screen axes: y down), for example away from the drawing's centre.
#[derive(Debug, Clone, Copy)]
pub struct Label {
    pub anchor: (i32, i32),
    pub size: (u32, u32),
    pub preferred: (f64, f64),
}

/// Gap between a point and its label, in pixels.
const GAP: i32 = 8;
/// Room kept around each label's text, in pixels.
const PAD: i32 = 4;

/// The top-left corner of each label's box, relative to its anchor, inside `bounds`
/// and clear of `obstacles` and of each other where there is room. Labels are placed
/// in order; one that fits nowhere goes in its preferred direction regardless.
pub fn place(labels: &[Label], bounds: Rect, obstacles: &[Rect]) -> Vec<(i32, i32)> {
    let mut taken: Vec<Rect> = obstacles.to_vec();
    labels
        .iter()
        .map(|label| {
            let candidates = candidates(label);
            // A little wider than the text: estimated sizes can be short by a glyph's
            // side bearings.
            let boxed = |offset: (i32, i32)| Rect {
                x: label.anchor.0 + offset.0 - PAD,
                y: label.anchor.1 + offset.1 - PAD,
                w: label.size.0 as i32 + 2 * PAD,
                h: label.size.1 as i32 + 2 * PAD,
            };
            let chosen = candidates
                .iter()
                .copied()
                .find(|&offset| {
                    let rect = boxed(offset);
                    rect.inside(&bounds) && !taken.iter().any(|t| t.overlaps(&rect))
                })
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

/// Offsets of the label's box in the eight directions, the directions nearest the
/// preferred one first; then the same stacked one, two and three lines farther out.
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
    let line = h + 2;
    (0..4)
        .flat_map(|level: i32| {
            directions.iter().map(move |&(dx, dy)| {
                // The box's edge or corner facing the point sits GAP away from it;
                // further levels move it out by whole lines (beside the point: down).
                let x = match dx.signum() {
                    1 => GAP,
                    -1 => -GAP - w,
                    _ => -w / 2,
                };
                let y = match dy.signum() {
                    1 => GAP + level * line,
                    -1 => -GAP - h - level * line,
                    _ => -h / 2 + level * line,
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
        let placed = rects(&labels, &place(&labels, BOUNDS, &[]));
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
        let offset = place(&[free], BOUNDS, &[])[0];
        assert_eq!(offset, (GAP, -15), "to the right, centred on the point");
        // Near the right edge the preferred side does not fit: it goes inside.
        let edge = Label {
            anchor: (980, 400),
            ..free
        };
        let rect = rects(&[edge], &place(&[edge], BOUNDS, &[]))[0];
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
        let rect = rects(&[label], &place(&[label], BOUNDS, &[obstacle]))[0];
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
        assert_eq!(place(&[huge], BOUNDS, &[])[0], (-1000, -GAP - 30), "above");
    }
}
