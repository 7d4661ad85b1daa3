//! One file per subcommand.
pub mod demo;
pub mod run;
pub mod replay;
pub mod robot_sim;
pub mod fit;
pub mod inspect;
pub mod eval;
pub mod latency;
pub mod synth;
pub mod inspect_recording;
