//! Offline fitting: cycles, reference, Lock rrr, the dense collection, uncertainty.
