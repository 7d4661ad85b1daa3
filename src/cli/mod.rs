//! One file per subcommand.
pub mod cell;
pub mod demo;
pub mod eval;
pub mod fit;
pub mod inspect;
pub mod inspect_recording;
pub mod latency;
pub mod replay;
pub mod robot_sim;
pub mod run;
pub mod synth;
