//! Offline fitting: cycles, reference, Lock rrr, the dense collection, uncertainty.
//!
//! Data path: recordings → joint angles → cycles → [`reference`] (mean and spread of the
//! resampled cycles, extended reference) → [`collection`] (one Lock [`rrr`] model every m frames)
//! → [`uncertainty`] per model → [`crate::model::Model`] → [`crate::model_file`].
//! [`bayes`] is Lock's Gibbs sampler for the posterior predictive.

pub mod rrr;
pub mod bayes;
