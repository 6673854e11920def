//! Training: the Adam optimiser with parameter groups and a step schedule, and image fitting.
pub mod adam;
pub mod avatar;
pub mod fit;
pub mod plot;
pub mod pose_fit;
pub mod run;
