//! Offline fitting: reference, Lock rrr, the dense collection, uncertainty.
//!
//! Data path (seed §4.2): recordings → joint angles → cycles ([`crate::recording::segment`])
//! → [`reference`](mod@reference) (mean and spread of the resampled cycles; bone lengths) →
//! [`collection`] (one Lock [`rrr`] model every m frames along the extended reference) →
//! [`uncertainty`] per model → [`crate::model::Model`] → [`crate::model_file`]. [`bayes`] is
//! Lock's Gibbs sampler for the posterior predictive.
//!
//! Called by `forewarn fit`, the evaluation commands and the benches. The cost is dominated by
//! the collection: one `rrr` fit per model (≈ 1–10 ms each), parallel over models.

pub mod bayes;
pub mod collection;
pub mod ensemble;
pub mod recordings;
pub mod reference;
pub mod rrr;
pub mod uncertainty;

pub use collection::{CollectionSettings, CollectionStats, Progress, StartMode, fit_collection, fit_collection_with_stats};
pub use reference::{Reference, ReferenceSettings, build_reference};
pub use uncertainty::UncertaintySettings;

/// What can go wrong while fitting a model collection.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum FitError {
    /// The cycles are unusable (none, too short, bad boundaries); the text says which.
    #[error("cycles: {0}")]
    Cycles(String),
    /// A frame of a cycle has a degenerate or non-finite segment.
    #[error("cycle {cycle}, frame {frame}: degenerate or non-finite segment at {joints}")]
    Degenerate {
        /// Cycle index (0-based, in the order given).
        cycle: usize,
        /// Frame within the cycle.
        frame: usize,
        /// Names of the affected joints.
        joints: String,
    },
    /// An invalid parameter; the text names it and its value.
    #[error("fit settings: {0}")]
    Settings(String),
    /// A regression fit failed.
    #[error("model {model} (newest extended frame {newest}): {source}")]
    Rrr {
        /// Model index in the collection.
        model: usize,
        /// Its newest predictor frame.
        newest: usize,
        /// The regression error.
        source: rrr::RrrError,
    },
}
