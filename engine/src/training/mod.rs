//! Training: the Adam optimiser with parameter groups and a step schedule, image fitting, the
//! avatar trainer (settings, regularisers, a whole run), and pose refits.
pub mod adam;
pub mod avatar;
pub mod config;
pub mod fit;
pub mod parts;
pub mod plot;
pub mod pose_fit;
mod regularizers;
pub mod run;
