//! Habitat ObjectNav metrics: DistanceToGoal, Success, SPL, DTS.
