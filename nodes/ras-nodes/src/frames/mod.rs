//! Frame selection (`frames.*`): which frames of the video the later stages look at.
pub mod close_views;
pub mod space_aware_sample;
