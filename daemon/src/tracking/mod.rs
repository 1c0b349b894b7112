//! Several people at once: per frame set, which 2D person in each camera is which 3D person
//! ([`association`]), one particle-filter fusion per person from a fixed pool of tracks with birth,
//! identity and death ([`tracker`]), and the people the box could not account for turned into a
//! stop reason when they are near the robot ([`guard`]).
//!
//! Data flow: the 2D stage fills one [`CameraPersons`] per rig camera per frame set (a bounded list
//! of unlabelled 15-joint poses, [`detections`]); [`Tracker::update`] associates and fuses them and
//! returns a [`FrameReport`]; [`Tracker::persons`] gives the safety engine one
//! [`crate::safety::PersonInput`] per track, and [`guard::doubt_fault`] the fault, if any, for
//! [`crate::safety::Engine::decide_with`]. Everything is allocated in [`Tracker::new`].

pub mod association;
pub mod detections;
pub mod guard;
pub mod tracker;

pub use association::AssociationConfig;
pub use detections::{CameraPersons, MAX_PERSONS_PER_CAMERA};
pub use guard::{doubt_fault, is_urgent, urgency_band_m, urgent_persons};
pub use tracker::{Doubt, DoubtKind, FrameReport, PersonSlot, Place, Track, Tracker, TrackerConfig, TrackerError};

/// Most tracks a pool may hold: as many as the safety engine takes persons.
pub const MAX_TRACKS: usize = crate::safety::MAX_PERSONS;
