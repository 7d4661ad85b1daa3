//! Offline fitting: cycles, reference, Lock rrr, the dense collection, uncertainty.

pub mod segment;
