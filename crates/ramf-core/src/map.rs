//! Landmark track bookkeeping (RAMF.md §3): a landmark is confirmed after `confirm_after`
//! sightings; a tentative one that is predicted in view but missed `drop_after` times is
//! removed as spurious. Known correspondences need none of this: every landmark is real.

use crate::error::{at_least_one, Result};

/// When landmarks are confirmed and dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TrackPolicy {
    /// Sightings (the first included) after which a landmark is permanent; 2 by default:
    /// one spurious reading never makes a landmark of the output map.
    pub confirm_after: u32,
    /// Scans in which a tentative landmark was in view but not seen before it is removed;
    /// 3 by default.
    pub drop_after: u32,
}

impl Default for TrackPolicy {
    fn default() -> Self {
        Self {
            confirm_after: 2,
            drop_after: 3,
        }
    }
}

impl TrackPolicy {
    /// Checks confirm_after ≥ 1 and drop_after ≥ 1.
    pub fn validate(&self) -> Result<()> {
        at_least_one("confirm_after", self.confirm_after.into())?;
        at_least_one("drop_after", self.drop_after.into())
    }
}

/// The sighting record of one landmark.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Track {
    pub sightings: u32,
    pub misses: u32,
}

impl Track {
    /// A track just created by its first sighting.
    pub fn first_sighting() -> Self {
        Self {
            sightings: 1,
            misses: 0,
        }
    }

    /// Whether the landmark is permanent (always, with known correspondences).
    pub fn confirmed(&self, policy: &TrackPolicy, known_correspondences: bool) -> bool {
        known_correspondences || self.sightings >= policy.confirm_after
    }

    /// Records a sighting.
    pub fn seen(&mut self) {
        self.sightings += 1;
    }

    /// Records a scan in which the landmark should have been seen but was not; true if it
    /// is now to be dropped.
    pub fn missed(&mut self, policy: &TrackPolicy, known_correspondences: bool) -> bool {
        if self.confirmed(policy, known_correspondences) {
            return false;
        }
        self.misses += 1;
        self.misses >= policy.drop_after
    }
}
