//! Target motions: the bright target's position and velocity as pure functions of time.
//!
//! A [`TargetMotion`] is the scenario-file description; [`TargetPath::new`] validates it
//! once and precomputes whatever tables the motion needs, after which every query is a
//! read-only lookup, so one path can be shared between threads and queried at any time
//! in any order.
//!
//! Times before 0 are handled per motion: circle, line and figure-eight simply extend
//! their formula, the random curve extends straight back along its start heading, and
//! waypoints hold the target at its first point.

use std::f64::consts::TAU;

use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};
use tracker_core::geometry::{Point2, Vector2, unit};

fn default_true() -> bool {
    true
}

/// How the target moves, as written in a scenario file (`kind = "circle"`, ...).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum TargetMotion {
    /// Constant speed on a circle, starting at `centre + radius * e(start_angle)`.
    Circle {
        centre: [f64; 2],
        radius_m: f64,
        speed_mps: f64,
        start_angle_rad: f64,
        #[serde(default = "default_true")]
        counter_clockwise: bool,
    },
    /// Constant velocity along a straight line.
    Line {
        start: [f64; 2],
        heading_rad: f64,
        speed_mps: f64,
    },
    /// Constant speed along `x = A sin s, y = (A / 2) sin 2s` about `centre`, with
    /// `A = half_width_m`: starts at the centre heading 45 degrees, sweeps the right
    /// lobe counter-clockwise, then the left lobe clockwise.
    FigureEight {
        centre: [f64; 2],
        half_width_m: f64,
        speed_mps: f64,
    },
    /// A smooth random wander at constant speed: the heading rate is a sum of a few
    /// sinusoids with seeded random amplitudes, frequencies and phases, scaled so its
    /// standard deviation is `turn_rate_std_rad_s` and its time scale about
    /// `correlation_time_s`. Tabulated up to [`TargetPath::HORIZON_S`], straight beyond.
    RandomCurve {
        start: [f64; 2],
        heading_rad: f64,
        speed_mps: f64,
        turn_rate_std_rad_s: f64,
        correlation_time_s: f64,
        seed: u64,
    },
    /// Straight segments at constant speed from the first point on, pausing `pause_s`
    /// at each waypoint reached: a target that stops and starts. Without `looped` the
    /// target stays at the last point; with it, it returns to the first and repeats.
    Waypoints {
        points: Vec<[f64; 2]>,
        speed_mps: f64,
        #[serde(default)]
        pause_s: f64,
        #[serde(default)]
        looped: bool,
    },
}

impl TargetMotion {
    /// The `kind` tag, for messages.
    pub fn kind(&self) -> &'static str {
        match self {
            TargetMotion::Circle { .. } => "circle",
            TargetMotion::Line { .. } => "line",
            TargetMotion::FigureEight { .. } => "figure_eight",
            TargetMotion::RandomCurve { .. } => "random_curve",
            TargetMotion::Waypoints { .. } => "waypoints",
        }
    }
}

/// A target motion parameter out of its valid range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TargetConfigError {
    #[error("target ({motion}): {field} = {value}: {reason}")]
    Invalid {
        motion: &'static str,
        field: String,
        value: f64,
        reason: &'static str,
    },
    #[error("target (waypoints): points: need at least 2 waypoints, got {count}")]
    TooFewWaypoints { count: usize },
    #[error("target (waypoints): points: all waypoints coincide, the path has no length")]
    DegenerateWaypoints,
}

/// Field checks for one motion, so each error carries the motion kind.
struct Checker {
    motion: &'static str,
}

impl Checker {
    fn fail(&self, field: &str, value: f64, reason: &'static str) -> TargetConfigError {
        TargetConfigError::Invalid {
            motion: self.motion,
            field: field.to_owned(),
            value,
            reason,
        }
    }

    fn finite(&self, field: &str, value: f64) -> Result<f64, TargetConfigError> {
        if value.is_finite() {
            Ok(value)
        } else {
            Err(self.fail(field, value, "must be finite"))
        }
    }

    fn positive(&self, field: &str, value: f64) -> Result<f64, TargetConfigError> {
        if value > 0.0 && value.is_finite() {
            Ok(value)
        } else {
            Err(self.fail(field, value, "must be finite and positive"))
        }
    }

    fn non_negative(&self, field: &str, value: f64) -> Result<f64, TargetConfigError> {
        if value >= 0.0 && value.is_finite() {
            Ok(value)
        } else {
            Err(self.fail(field, value, "must be finite and non-negative"))
        }
    }

    fn point(&self, field: &str, p: [f64; 2]) -> Result<Point2<f64>, TargetConfigError> {
        let x = self.finite(&format!("{field}[0]"), p[0])?;
        let y = self.finite(&format!("{field}[1]"), p[1])?;
        Ok(Point2::new(x, y))
    }
}

/// A validated target motion with its precomputed tables; queries are pure.
#[derive(Clone)]
pub struct TargetPath {
    motion: TargetMotion,
    path: Path,
}

// Hand-written so a random curve's quarter-million-point table is not printed.
impl std::fmt::Debug for TargetPath {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TargetPath")
            .field("motion", &self.motion)
            .finish_non_exhaustive()
    }
}

#[derive(Clone)]
enum Path {
    Circle {
        centre: Point2<f64>,
        radius: f64,
        start_angle: f64,
        /// Signed: positive counter-clockwise.
        angular_rate: f64,
    },
    Line {
        start: Point2<f64>,
        velocity: Vector2<f64>,
    },
    FigureEight(FigureEight),
    RandomCurve(RandomCurve),
    Waypoints(Waypoints),
}

impl TargetPath {
    /// The random curve is tabulated up to this time; beyond it the target goes straight
    /// on along its last heading at the same speed. 20 minutes covers every scenario in
    /// the project several times over.
    pub const HORIZON_S: f64 = 1200.0;
    /// Random-curve table step: 240 000 points (under 4 MB), and linear interpolation
    /// between them is off the true curve by at most `v * turn_rate * step^2 / 8`,
    /// 50 nm at 3 cm/s and 0.5 rad/s.
    pub const RANDOM_CURVE_STEP_S: f64 = 0.005;

    /// Validates `motion` and precomputes its tables.
    pub fn new(motion: &TargetMotion) -> Result<Self, TargetConfigError> {
        let check = Checker {
            motion: motion.kind(),
        };
        let path = match *motion {
            TargetMotion::Circle {
                centre,
                radius_m,
                speed_mps,
                start_angle_rad,
                counter_clockwise,
            } => {
                let centre = check.point("centre", centre)?;
                let radius = check.positive("radius_m", radius_m)?;
                // Speed 0 is a stationary target; direction comes from the flag, not the sign.
                let speed = check.non_negative("speed_mps", speed_mps)?;
                let start_angle = check.finite("start_angle_rad", start_angle_rad)?;
                let sign = if counter_clockwise { 1.0 } else { -1.0 };
                Path::Circle {
                    centre,
                    radius,
                    start_angle,
                    angular_rate: sign * speed / radius,
                }
            }
            TargetMotion::Line {
                start,
                heading_rad,
                speed_mps,
            } => {
                let start = check.point("start", start)?;
                let heading = check.finite("heading_rad", heading_rad)?;
                let speed = check.non_negative("speed_mps", speed_mps)?;
                Path::Line {
                    start,
                    velocity: speed * unit(heading),
                }
            }
            TargetMotion::FigureEight {
                centre,
                half_width_m,
                speed_mps,
            } => {
                let centre = check.point("centre", centre)?;
                let half_width = check.positive("half_width_m", half_width_m)?;
                let speed = check.non_negative("speed_mps", speed_mps)?;
                Path::FigureEight(FigureEight::new(centre, half_width, speed))
            }
            TargetMotion::RandomCurve {
                start,
                heading_rad,
                speed_mps,
                turn_rate_std_rad_s,
                correlation_time_s,
                seed,
            } => {
                let start = check.point("start", start)?;
                let heading = check.finite("heading_rad", heading_rad)?;
                let speed = check.non_negative("speed_mps", speed_mps)?;
                let turn_std = check.non_negative("turn_rate_std_rad_s", turn_rate_std_rad_s)?;
                let correlation = check.positive("correlation_time_s", correlation_time_s)?;
                Path::RandomCurve(RandomCurve::new(
                    start,
                    heading,
                    speed,
                    turn_std,
                    correlation,
                    seed,
                ))
            }
            TargetMotion::Waypoints {
                ref points,
                speed_mps,
                pause_s,
                looped,
            } => {
                if points.len() < 2 {
                    return Err(TargetConfigError::TooFewWaypoints {
                        count: points.len(),
                    });
                }
                let points = points
                    .iter()
                    .enumerate()
                    .map(|(i, &p)| check.point(&format!("points[{i}]"), p))
                    .collect::<Result<Vec<_>, _>>()?;
                // Speed 0 would never reach the next waypoint.
                let speed = check.positive("speed_mps", speed_mps)?;
                let pause = check.non_negative("pause_s", pause_s)?;
                Path::Waypoints(Waypoints::new(&points, speed, pause, looped)?)
            }
        };
        Ok(Self {
            motion: motion.clone(),
            path,
        })
    }

    /// The motion this path was built from.
    pub fn motion(&self) -> &TargetMotion {
        &self.motion
    }

    /// Target position at `time_s`.
    pub fn position(&self, time_s: f64) -> Point2<f64> {
        match &self.path {
            Path::Circle {
                centre,
                radius,
                start_angle,
                angular_rate,
            } => centre + *radius * unit(start_angle + angular_rate * time_s),
            Path::Line { start, velocity } => start + velocity * time_s,
            Path::FigureEight(curve) => curve.position(time_s),
            Path::RandomCurve(curve) => curve.position(time_s),
            Path::Waypoints(route) => route.state(time_s).0,
        }
    }

    /// Target velocity at `time_s` (the exact derivative of [`Self::position`], zero
    /// while a waypoint target pauses).
    pub fn velocity(&self, time_s: f64) -> Vector2<f64> {
        match &self.path {
            Path::Circle {
                radius,
                start_angle,
                angular_rate,
                ..
            } => {
                let phi = start_angle + angular_rate * time_s;
                radius * angular_rate * Vector2::new(-phi.sin(), phi.cos())
            }
            Path::Line { velocity, .. } => *velocity,
            Path::FigureEight(curve) => curve.velocity(time_s),
            Path::RandomCurve(curve) => curve.velocity(time_s),
            Path::Waypoints(route) => route.state(time_s).1,
        }
    }

    /// Time after which the motion repeats, for periodic motions that move: a circle,
    /// a figure-eight and looped waypoints.
    pub fn period_s(&self) -> Option<f64> {
        match &self.path {
            Path::Circle { angular_rate, .. } if *angular_rate != 0.0 => {
                Some(TAU / angular_rate.abs())
            }
            Path::FigureEight(curve) if curve.speed > 0.0 => Some(curve.length / curve.speed),
            Path::Waypoints(route) if route.looped => Some(route.duration),
            _ => None,
        }
    }
}

/// Figure-eight, reparametrised by arc length through a table of the cumulative length
/// `L(s)` at evenly spaced curve parameters.
#[derive(Clone)]
struct FigureEight {
    centre: Point2<f64>,
    half_width: f64,
    speed: f64,
    /// Length of one full loop.
    length: f64,
    /// `L(k * ds)` for k = 0..=SEGMENTS.
    cumulative: Vec<f64>,
}

impl FigureEight {
    /// 1024 segments with Gauss-Legendre per segment and Hermite inversion leave the
    /// arc-length parametrisation exact to far below a micrometre.
    const SEGMENTS: usize = 1024;

    fn new(centre: Point2<f64>, half_width: f64, speed: f64) -> Self {
        // Five-point Gauss-Legendre: the integrand is smooth, so each segment is exact
        // to rounding.
        const NODES: [f64; 5] = [
            -0.906_179_845_938_664,
            -0.538_469_310_105_683,
            0.0,
            0.538_469_310_105_683,
            0.906_179_845_938_664,
        ];
        const WEIGHTS: [f64; 5] = [
            0.236_926_885_056_189,
            0.478_628_670_499_366,
            0.568_888_888_888_889,
            0.478_628_670_499_366,
            0.236_926_885_056_189,
        ];
        let mut curve = Self {
            centre,
            half_width,
            speed,
            length: 0.0,
            cumulative: Vec::with_capacity(Self::SEGMENTS + 1),
        };
        let ds = Self::step();
        let mut total = 0.0;
        curve.cumulative.push(0.0);
        for k in 0..Self::SEGMENTS {
            let mid = (k as f64 + 0.5) * ds;
            let segment: f64 = NODES
                .iter()
                .zip(WEIGHTS)
                .map(|(x, w)| w * curve.derivative(mid + 0.5 * ds * x).norm())
                .sum();
            total += 0.5 * ds * segment;
            curve.cumulative.push(total);
        }
        curve.length = total;
        curve
    }

    fn step() -> f64 {
        TAU / Self::SEGMENTS as f64
    }

    fn derivative(&self, s: f64) -> Vector2<f64> {
        // Never zero: cos s = 0 forces cos 2s = -1, so the parametrisation is regular.
        self.half_width * Vector2::new(s.cos(), (2.0 * s).cos())
    }

    /// Curve parameter at arc length `ell` in [0, length].
    fn parameter_at(&self, ell: f64) -> f64 {
        let last = Self::SEGMENTS - 1;
        let k = self
            .cumulative
            .partition_point(|&l| l <= ell)
            .saturating_sub(1)
            .min(last);
        let ds = Self::step();
        let (l0, l1) = (self.cumulative[k], self.cumulative[k + 1]);
        let (s0, s1) = (k as f64 * ds, (k + 1) as f64 * ds);
        // Cubic Hermite in ell: ds/d(ell) = 1 / |r'(s)| is known exactly at the nodes.
        let h = l1 - l0;
        let (m0, m1) = (
            1.0 / self.derivative(s0).norm(),
            1.0 / self.derivative(s1).norm(),
        );
        let u = ((ell - l0) / h).clamp(0.0, 1.0);
        let (u2, u3) = (u * u, u * u * u);
        (2.0 * u3 - 3.0 * u2 + 1.0) * s0
            + (u3 - 2.0 * u2 + u) * h * m0
            + (-2.0 * u3 + 3.0 * u2) * s1
            + (u3 - u2) * h * m1
    }

    fn parameter_at_time(&self, time_s: f64) -> f64 {
        self.parameter_at((self.speed * time_s).rem_euclid(self.length))
    }

    fn position(&self, time_s: f64) -> Point2<f64> {
        let s = self.parameter_at_time(time_s);
        self.centre + self.half_width * Vector2::new(s.sin(), 0.5 * (2.0 * s).sin())
    }

    fn velocity(&self, time_s: f64) -> Vector2<f64> {
        // Direction from the exact tangent, so the speed is exactly `speed`.
        let tangent = self.derivative(self.parameter_at_time(time_s));
        self.speed * tangent / tangent.norm()
    }
}

/// One sinusoidal component of the random curve's heading rate.
#[derive(Clone, Copy)]
struct Sinusoid {
    amplitude: f64,
    angular_frequency: f64,
    phase: f64,
}

/// Random curve: analytic heading, position tabulated by Simpson integration.
#[derive(Clone)]
struct RandomCurve {
    start: Point2<f64>,
    start_heading: f64,
    speed: f64,
    components: Vec<Sinusoid>,
    /// Position at k * RANDOM_CURVE_STEP_S, k = 0..=steps.
    table: Vec<Point2<f64>>,
}

impl RandomCurve {
    /// A few components are enough to look irregular while staying cheap to evaluate.
    const COMPONENTS: usize = 8;
    /// Frequency band, as multiples of 1 / correlation_time: two octaves either side.
    const BAND: (f64, f64) = (0.25, 4.0);

    fn new(
        start: Point2<f64>,
        start_heading: f64,
        speed: f64,
        turn_rate_std: f64,
        correlation_time: f64,
        seed: u64,
    ) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (low, high) = (
            Self::BAND.0 / correlation_time,
            Self::BAND.1 / correlation_time,
        );
        let ratio = (high / low).powf(1.0 / Self::COMPONENTS as f64);
        // One frequency per log-spaced band, jittered within its middle 60%: random, yet
        // never two nearly equal frequencies, whose slow beat would keep the sample
        // variance from settling over a finite run. The draw order (amplitude, jitter,
        // phase per component) is part of what a seed means.
        let mut components: Vec<Sinusoid> = (0..Self::COMPONENTS)
            .map(|k| {
                let amplitude = rng.random_range(0.5..1.0);
                let jitter = rng.random_range(-0.3..0.3);
                let phase = rng.random_range(0.0..TAU);
                Sinusoid {
                    amplitude,
                    angular_frequency: low * ratio.powf(k as f64 + 0.5 + jitter),
                    phase,
                }
            })
            .collect();
        // A sum of sinusoids at distinct frequencies has long-run variance sum(a^2) / 2.
        let raw_variance: f64 = components.iter().map(|c| 0.5 * c.amplitude.powi(2)).sum();
        let scale = turn_rate_std / raw_variance.sqrt();
        for c in &mut components {
            c.amplitude *= scale;
        }

        let mut curve = Self {
            start,
            start_heading,
            speed,
            components,
            table: Vec::new(),
        };
        curve.table = curve.integrate();
        curve
    }

    fn steps() -> usize {
        (TargetPath::HORIZON_S / TargetPath::RANDOM_CURVE_STEP_S).round() as usize
    }

    fn heading(&self, time_s: f64) -> f64 {
        // Closed-form integral of the heading rate, zero at t = 0.
        self.start_heading
            + self
                .components
                .iter()
                .map(|c| {
                    c.amplitude / c.angular_frequency
                        * (c.phase.cos() - (c.angular_frequency * time_s + c.phase).cos())
                })
                .sum::<f64>()
    }

    fn integrate(&self) -> Vec<Point2<f64>> {
        let dt = TargetPath::RANDOM_CURVE_STEP_S;
        let steps = Self::steps();
        let mut table = Vec::with_capacity(steps + 1);
        let mut position = self.start;
        let mut heading_start = self.heading(0.0);
        table.push(position);
        for k in 0..steps {
            let t0 = k as f64 * dt;
            let heading_mid = self.heading(t0 + 0.5 * dt);
            let heading_end = self.heading(t0 + dt);
            // Simpson's rule on the unit velocity.
            let mean_direction =
                (unit(heading_start) + 4.0 * unit(heading_mid) + unit(heading_end)) / 6.0;
            position += self.speed * dt * mean_direction;
            table.push(position);
            heading_start = heading_end;
        }
        table
    }

    fn last(&self) -> Point2<f64> {
        self.table.last().copied().unwrap_or(self.start)
    }

    fn position(&self, time_s: f64) -> Point2<f64> {
        let horizon = TargetPath::HORIZON_S;
        // Written so a NaN time falls into the first branch and yields NaN, not a panic.
        if time_s.is_nan() || time_s <= 0.0 {
            return self.start + self.speed * time_s * unit(self.start_heading);
        }
        if time_s >= horizon {
            return self.last() + self.speed * (time_s - horizon) * unit(self.heading(horizon));
        }
        let u = time_s / TargetPath::RANDOM_CURVE_STEP_S;
        let k = (u.floor() as usize).min(self.table.len().saturating_sub(2));
        match (self.table.get(k), self.table.get(k + 1)) {
            (Some(a), Some(b)) => a + (b - a) * (u - k as f64),
            _ => self.last(),
        }
    }

    fn velocity(&self, time_s: f64) -> Vector2<f64> {
        let t = if time_s > 0.0 {
            time_s.min(TargetPath::HORIZON_S)
        } else {
            0.0
        };
        self.speed * unit(self.heading(t))
    }
}

/// One constant-velocity piece of a waypoint route (a pause has zero velocity).
#[derive(Clone, Copy)]
struct Phase {
    start_s: f64,
    from: Point2<f64>,
    velocity: Vector2<f64>,
}

#[derive(Clone)]
struct Waypoints {
    /// In time order, starting at t = 0.
    phases: Vec<Phase>,
    /// End of the last phase: the loop period, or when a one-way route arrives.
    duration: f64,
    looped: bool,
    first: Point2<f64>,
    last: Point2<f64>,
}

impl Waypoints {
    fn new(
        points: &[Point2<f64>],
        speed: f64,
        pause: f64,
        looped: bool,
    ) -> Result<Self, TargetConfigError> {
        let (Some(&first), Some(&last)) = (points.first(), points.last()) else {
            return Err(TargetConfigError::TooFewWaypoints {
                count: points.len(),
            });
        };
        let mut legs: Vec<(Point2<f64>, Point2<f64>)> =
            points.windows(2).map(|w| (w[0], w[1])).collect();
        if looped {
            legs.push((last, first));
        }
        let mut phases = Vec::new();
        let mut time = 0.0;
        let leg_count = legs.len();
        for (i, (from, to)) in legs.into_iter().enumerate() {
            let length = (to - from).norm();
            // Zero-length legs (a repeated point) take no time and add no phase.
            if length > 0.0 {
                phases.push(Phase {
                    start_s: time,
                    from,
                    velocity: (to - from) * (speed / length),
                });
                time += length / speed;
            }
            // A one-way route ends at its last point for good, so no pause is needed there.
            let final_arrival = !looped && i + 1 == leg_count;
            if pause > 0.0 && !final_arrival {
                phases.push(Phase {
                    start_s: time,
                    from: to,
                    velocity: Vector2::zeros(),
                });
                time += pause;
            }
        }
        if !phases.iter().any(|p| p.velocity != Vector2::zeros()) {
            return Err(TargetConfigError::DegenerateWaypoints);
        }
        Ok(Self {
            phases,
            duration: time,
            looped,
            first,
            last,
        })
    }

    /// Position and velocity at `time_s`.
    fn state(&self, time_s: f64) -> (Point2<f64>, Vector2<f64>) {
        // Before the start (or at a NaN time) the target waits at its first point.
        if time_s.is_nan() || time_s <= 0.0 {
            return (self.first, Vector2::zeros());
        }
        let t = if self.looped {
            time_s.rem_euclid(self.duration)
        } else if time_s >= self.duration {
            return (self.last, Vector2::zeros());
        } else {
            time_s
        };
        let index = self
            .phases
            .partition_point(|p| p.start_s <= t)
            .saturating_sub(1);
        match self.phases.get(index) {
            Some(phase) => (
                phase.from + phase.velocity * (t - phase.start_s),
                phase.velocity,
            ),
            None => (self.first, Vector2::zeros()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::{FRAC_PI_2, PI};
    use tracker_core::geometry::wrap_angle;

    fn close(a: Point2<f64>, b: Point2<f64>, tol: f64) -> bool {
        (a - b).norm() <= tol
    }

    fn vclose(a: Vector2<f64>, b: Vector2<f64>, tol: f64) -> bool {
        (a - b).norm() <= tol
    }

    fn path(motion: TargetMotion) -> TargetPath {
        match TargetPath::new(&motion) {
            Ok(p) => p,
            Err(e) => panic!("{motion:?} rejected: {e}"),
        }
    }

    fn figure_eight(speed: f64) -> TargetPath {
        path(TargetMotion::FigureEight {
            centre: [0.5, -0.25],
            half_width_m: 0.4,
            speed_mps: speed,
        })
    }

    fn random_curve(seed: u64) -> TargetPath {
        path(TargetMotion::RandomCurve {
            start: [0.0, 0.0],
            heading_rad: 0.3,
            speed_mps: 0.03,
            turn_rate_std_rad_s: 0.5,
            correlation_time_s: 2.0,
            seed,
        })
    }

    #[test]
    fn paths_are_send_and_sync() {
        fn assert_send_sync<T: Send + Sync>() {}
        assert_send_sync::<TargetPath>();
    }

    #[test]
    fn circle_position_and_velocity_by_hand() {
        let (r, v) = (0.4, 0.03);
        let ccw = path(TargetMotion::Circle {
            centre: [1.0, 2.0],
            radius_m: r,
            speed_mps: v,
            start_angle_rad: FRAC_PI_2,
            counter_clockwise: true,
        });
        let quarter = FRAC_PI_2 * r / v;
        assert!(close(ccw.position(0.0), Point2::new(1.0, 2.4), 1e-12));
        assert!(vclose(ccw.velocity(0.0), Vector2::new(-v, 0.0), 1e-12));
        assert!(close(ccw.position(quarter), Point2::new(0.6, 2.0), 1e-12));
        assert!(vclose(ccw.velocity(quarter), Vector2::new(0.0, -v), 1e-12));
        let period = ccw.period_s().expect("moving circle is periodic");
        assert!((period - TAU * r / v).abs() < 1e-9);
        for k in 0..50 {
            let t = k as f64 * 1.7;
            assert!((ccw.velocity(t).norm() - v).abs() < 1e-12);
            assert!(((ccw.position(t) - Point2::new(1.0, 2.0)).norm() - r).abs() < 1e-12);
        }

        let cw = path(TargetMotion::Circle {
            centre: [1.0, 2.0],
            radius_m: r,
            speed_mps: v,
            start_angle_rad: FRAC_PI_2,
            counter_clockwise: false,
        });
        assert!(vclose(cw.velocity(0.0), Vector2::new(v, 0.0), 1e-12));
        assert!(close(cw.position(quarter), Point2::new(1.4, 2.0), 1e-12));
    }

    #[test]
    fn line_moves_at_constant_velocity() {
        let line = path(TargetMotion::Line {
            start: [0.1, 0.2],
            heading_rad: PI / 6.0,
            speed_mps: 0.05,
        });
        let expected_velocity = 0.05 * Vector2::new((PI / 6.0).cos(), 0.5);
        for t in [-3.0, 0.0, 1.0, 10.0, 100.0] {
            assert!(vclose(line.velocity(t), expected_velocity, 1e-12));
            let expected = Point2::new(0.1, 0.2) + expected_velocity * t;
            assert!(close(line.position(t), expected, 1e-12));
        }
        assert_eq!(line.period_s(), None);
    }

    #[test]
    fn figure_eight_has_constant_speed_and_closes_after_one_period() {
        let v = 0.03;
        let eight = figure_eight(v);
        let centre = Point2::new(0.5, -0.25);
        let period = eight.period_s().expect("moving figure-eight is periodic");
        assert!(close(eight.position(0.0), centre, 1e-12));
        assert!(close(eight.position(period), centre, 1e-9));
        assert!(close(
            eight.position(3.0 * period + 7.0),
            eight.position(7.0),
            1e-9
        ));
        // By symmetry a quarter of the length reaches the right tip, three quarters the left.
        assert!(close(
            eight.position(0.25 * period),
            Point2::new(0.9, -0.25),
            1e-9
        ));
        assert!(close(
            eight.position(0.75 * period),
            Point2::new(0.1, -0.25),
            1e-9
        ));
        assert!(close(eight.position(0.5 * period), centre, 1e-9));

        let dt = 0.05;
        let samples = 2000;
        for k in 0..samples {
            let t = k as f64 * period / samples as f64;
            let speed = (eight.position(t + dt) - eight.position(t)).norm() / dt;
            assert!((speed / v - 1.0).abs() < 0.01, "speed {speed} at {t}");
            assert!((eight.velocity(t).norm() - v).abs() < 1e-12);
            // The analytic velocity matches the tabulated positions.
            let central = (eight.position(t + 1e-3) - eight.position(t - 1e-3)) / 2e-3;
            assert!(vclose(central, eight.velocity(t), 1e-6 * v + 1e-9));
        }
    }

    #[test]
    fn figure_eight_at_rest_stays_at_centre() {
        let eight = figure_eight(0.0);
        assert!(close(eight.position(123.0), Point2::new(0.5, -0.25), 1e-12));
        assert_eq!(eight.velocity(5.0), Vector2::zeros());
        assert_eq!(eight.period_s(), None);
    }

    #[test]
    fn waypoints_pause_then_move_on() {
        let route = path(TargetMotion::Waypoints {
            points: vec![[0.0, 0.0], [0.1, 0.0], [0.1, 0.1]],
            speed_mps: 0.05,
            pause_s: 1.0,
            looped: false,
        });
        assert!(close(route.position(-1.0), Point2::new(0.0, 0.0), 1e-12));
        assert!(close(route.position(1.0), Point2::new(0.05, 0.0), 1e-12));
        assert!(vclose(route.velocity(1.0), Vector2::new(0.05, 0.0), 1e-12));
        // Arrives at t = 2, waits until t = 3.
        for t in [2.0, 2.3, 2.999] {
            assert!(
                close(route.position(t), Point2::new(0.1, 0.0), 1e-12),
                "{t}"
            );
            assert_eq!(route.velocity(t), Vector2::zeros());
        }
        assert!(close(route.position(3.5), Point2::new(0.1, 0.025), 1e-12));
        assert!(vclose(route.velocity(3.5), Vector2::new(0.0, 0.05), 1e-12));
        // Arrives at the end at t = 5 and stays.
        for t in [5.0, 6.0, 1000.0] {
            assert!(close(route.position(t), Point2::new(0.1, 0.1), 1e-12));
            assert_eq!(route.velocity(t), Vector2::zeros());
        }
        assert_eq!(route.period_s(), None);
    }

    #[test]
    fn looped_waypoints_repeat_with_a_pause_at_every_point() {
        let route = path(TargetMotion::Waypoints {
            points: vec![[0.0, 0.0], [0.1, 0.0], [0.1, 0.1]],
            speed_mps: 0.05,
            pause_s: 0.5,
            looped: true,
        });
        let legs = (0.1 + 0.1 + 0.02_f64.sqrt()) / 0.05;
        let period = route.period_s().expect("looped route is periodic");
        assert!((period - (legs + 1.5)).abs() < 1e-12);
        // The closing pause at the first point, just before the loop restarts.
        assert!(close(
            route.position(period - 0.25),
            Point2::new(0.0, 0.0),
            1e-12
        ));
        assert_eq!(route.velocity(period - 0.25), Vector2::zeros());
        for t in [0.3, 2.2, 3.9, 6.0] {
            assert!(close(
                route.position(t + 2.0 * period),
                route.position(t),
                1e-9
            ));
        }
    }

    #[test]
    fn random_curve_is_deterministic_by_seed() {
        let (a, b, c) = (random_curve(11), random_curve(11), random_curve(12));
        let mut differ = false;
        for k in 0..100 {
            let t = k as f64 * 7.3;
            assert_eq!(a.position(t), b.position(t));
            assert_eq!(a.velocity(t), b.velocity(t));
            differ |= (a.position(t) - c.position(t)).norm() > 1e-3;
        }
        assert!(differ);
        assert!(close(a.position(0.0), Point2::new(0.0, 0.0), 1e-15));
        assert!(vclose(a.velocity(0.0), 0.03 * unit(0.3), 1e-15));
    }

    #[test]
    fn random_curve_keeps_its_speed() {
        let curve = random_curve(3);
        let dt = 0.05;
        let mut t = 0.0;
        while t < TargetPath::HORIZON_S + 20.0 {
            let speed = (curve.position(t + dt) - curve.position(t)).norm() / dt;
            assert!((speed / 0.03 - 1.0).abs() < 0.01, "speed {speed} at {t}");
            assert!((curve.velocity(t).norm() - 0.03).abs() < 1e-12);
            t += 0.37;
        }
    }

    #[test]
    fn random_curve_heading_rate_has_the_configured_std() {
        for seed in [1, 2, 3, 4] {
            let curve = random_curve(seed);
            let dt = 0.05;
            let steps = (TargetPath::HORIZON_S / dt) as usize;
            let rates: Vec<f64> = (0..steps)
                .map(|k| {
                    let t = k as f64 * dt;
                    let (v0, v1) = (curve.velocity(t), curve.velocity(t + dt));
                    wrap_angle(v1.y.atan2(v1.x) - v0.y.atan2(v0.x)) / dt
                })
                .collect();
            let n = rates.len() as f64;
            let mean = rates.iter().sum::<f64>() / n;
            let std = (rates.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n).sqrt();
            assert!((std / 0.5 - 1.0).abs() < 0.3, "seed {seed}: std {std}");
            assert!(mean.abs() < 0.1, "seed {seed}: mean {mean}");
        }
    }

    #[test]
    fn random_curve_goes_straight_beyond_the_horizon_and_before_zero() {
        let curve = random_curve(5);
        let h = TargetPath::HORIZON_S;
        let at_horizon = curve.position(h);
        let velocity = curve.velocity(h);
        assert!(close(curve.position(h - 1e-6), at_horizon, 1e-7));
        for extra in [1.0, 10.0, 100.0] {
            assert!(close(
                curve.position(h + extra),
                at_horizon + velocity * extra,
                1e-9
            ));
            assert_eq!(curve.velocity(h + extra), velocity);
        }
        assert!(close(
            curve.position(-2.0),
            Point2::new(0.0, 0.0) - 0.06 * unit(0.3),
            1e-12
        ));
    }

    #[test]
    fn straight_random_curve_without_turning() {
        let curve = path(TargetMotion::RandomCurve {
            start: [1.0, 1.0],
            heading_rad: 0.0,
            speed_mps: 0.1,
            turn_rate_std_rad_s: 0.0,
            correlation_time_s: 1.0,
            seed: 0,
        });
        assert!(close(curve.position(100.0), Point2::new(11.0, 1.0), 1e-9));
    }

    #[test]
    fn invalid_configurations_name_the_field() {
        let cases: Vec<(TargetMotion, &str)> = vec![
            (
                TargetMotion::Circle {
                    centre: [0.0, 0.0],
                    radius_m: 0.0,
                    speed_mps: 0.03,
                    start_angle_rad: 0.0,
                    counter_clockwise: true,
                },
                "radius_m",
            ),
            (
                TargetMotion::Circle {
                    centre: [0.0, f64::NAN],
                    radius_m: 0.4,
                    speed_mps: 0.03,
                    start_angle_rad: 0.0,
                    counter_clockwise: true,
                },
                "centre[1]",
            ),
            (
                TargetMotion::Circle {
                    centre: [0.0, 0.0],
                    radius_m: 0.4,
                    speed_mps: -0.03,
                    start_angle_rad: 0.0,
                    counter_clockwise: true,
                },
                "speed_mps",
            ),
            (
                TargetMotion::Line {
                    start: [0.0, 0.0],
                    heading_rad: f64::INFINITY,
                    speed_mps: 0.03,
                },
                "heading_rad",
            ),
            (
                TargetMotion::FigureEight {
                    centre: [0.0, 0.0],
                    half_width_m: -0.4,
                    speed_mps: 0.03,
                },
                "half_width_m",
            ),
            (
                TargetMotion::RandomCurve {
                    start: [0.0, 0.0],
                    heading_rad: 0.0,
                    speed_mps: 0.03,
                    turn_rate_std_rad_s: 0.5,
                    correlation_time_s: 0.0,
                    seed: 1,
                },
                "correlation_time_s",
            ),
            (
                TargetMotion::RandomCurve {
                    start: [0.0, 0.0],
                    heading_rad: 0.0,
                    speed_mps: 0.03,
                    turn_rate_std_rad_s: -1.0,
                    correlation_time_s: 2.0,
                    seed: 1,
                },
                "turn_rate_std_rad_s",
            ),
            (
                TargetMotion::Waypoints {
                    points: vec![[0.0, 0.0], [1.0, 0.0]],
                    speed_mps: 0.0,
                    pause_s: 0.0,
                    looped: false,
                },
                "speed_mps",
            ),
            (
                TargetMotion::Waypoints {
                    points: vec![[0.0, 0.0], [1.0, 0.0]],
                    speed_mps: 0.1,
                    pause_s: -1.0,
                    looped: false,
                },
                "pause_s",
            ),
            (
                TargetMotion::Waypoints {
                    points: vec![[0.0, 0.0], [1.0, f64::NAN]],
                    speed_mps: 0.1,
                    pause_s: 0.0,
                    looped: false,
                },
                "points[1][1]",
            ),
        ];
        for (motion, field) in cases {
            let err = TargetPath::new(&motion).expect_err(field);
            match &err {
                TargetConfigError::Invalid { field: named, .. } => assert_eq!(named, field),
                other => panic!("{field}: unexpected {other:?}"),
            }
            assert!(err.to_string().contains(field), "{err}");
            assert!(err.to_string().contains(motion.kind()), "{err}");
        }

        let one_point = TargetMotion::Waypoints {
            points: vec![[0.0, 0.0]],
            speed_mps: 0.1,
            pause_s: 0.0,
            looped: true,
        };
        assert_eq!(
            TargetPath::new(&one_point).expect_err("one point"),
            TargetConfigError::TooFewWaypoints { count: 1 }
        );
        let same_points = TargetMotion::Waypoints {
            points: vec![[0.2, 0.2], [0.2, 0.2]],
            speed_mps: 0.1,
            pause_s: 1.0,
            looped: true,
        };
        let err = TargetPath::new(&same_points).expect_err("no length");
        assert_eq!(err, TargetConfigError::DegenerateWaypoints);
        assert!(err.to_string().contains("points"));
    }

    #[test]
    fn zero_speed_is_a_stationary_target_where_meaningful() {
        let still = path(TargetMotion::Circle {
            centre: [0.0, 0.0],
            radius_m: 0.4,
            speed_mps: 0.0,
            start_angle_rad: 0.0,
            counter_clockwise: true,
        });
        assert!(close(still.position(50.0), Point2::new(0.4, 0.0), 1e-12));
        assert_eq!(still.period_s(), None);
        let line = path(TargetMotion::Line {
            start: [0.3, 0.3],
            heading_rad: 1.0,
            speed_mps: 0.0,
        });
        assert_eq!(line.velocity(3.0), Vector2::zeros());
    }

    proptest! {
        /// No motion ever moves faster than its speed between two queries.
        #[test]
        fn positions_are_continuous_at_the_configured_speed(
            t in -10.0..1300.0f64,
            dt in 1e-4..1.0f64,
            which in 0usize..3,
        ) {
            let motion = match which {
                0 => TargetMotion::FigureEight { centre: [0.0, 0.0], half_width_m: 0.4, speed_mps: 0.05 },
                1 => TargetMotion::Waypoints {
                    points: vec![[0.0, 0.0], [0.3, 0.0], [0.3, 0.2], [0.0, 0.0]],
                    speed_mps: 0.05,
                    pause_s: 2.0,
                    looped: true,
                },
                _ => TargetMotion::Circle {
                    centre: [0.0, 0.0], radius_m: 0.4, speed_mps: 0.05,
                    start_angle_rad: 0.0, counter_clockwise: false,
                },
            };
            let target = path(motion);
            let step = (target.position(t + dt) - target.position(t)).norm();
            prop_assert!(step <= 0.05 * dt * (1.0 + 1e-6) + 1e-9, "step {} over {}", step, dt);
        }
    }
}
