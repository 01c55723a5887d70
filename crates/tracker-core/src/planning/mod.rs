//! The high-level planner: at each event, re-anchor the formation on the newest target
//! estimate and hand each robot a constant-(v, omega) reference arc until the next event.

mod arc;
mod event;
mod formation;

pub use arc::ReferenceArc;
pub use event::{EventPlan, PlannerConfig, Reanchoring, StepReading, TeammatePosition, plan_event};
pub use formation::{FeasibilityError, FormationConfig, Role};
