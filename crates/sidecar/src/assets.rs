//! The files the binary carries inside itself, so that it runs from any working directory:
//! the bundled robots, the default configuration and the default model.
//!
//! Input → output: a path or spec given by the user (`--robot-model`, `--model`, `--config`,
//! the `model` / `robot` keys of the config) → the file on disk or an embedded copy.
//! Called once at start-up by [`crate::robot::RobotModel::load`], [`crate::model_file::load_model`]
//! and `forewarn run --config`. Cost: none at run time (the bytes are in the binary's
//! read-only data; the model, ≈ 6 MB, is decoded like a file).
//!
//! # Specs
//! | spec | what | file it was built from |
//! |---|---|---|
//! | `builtin:ur5e` | the UR5e from URDF | `models/robots/ur5e.urdf`, `ur5e.forewarn.toml` |
//! | `builtin:panda` | the Franka Panda with its hand, from URDF | `models/robots/panda.urdf`, `panda.forewarn.toml` |
//! | `builtin:ur10e` | the UR10e from URDF | `models/robots/ur10e.urdf`, `ur10e.forewarn.toml` |
//! | `builtin:ur5e-dh` | the UR5e DH robot file (the default robot's fallback) | `models/robots/ur5e.toml` |
//! | `builtin:synthetic-default` | the default model (fitted by `forewarn fit`, see models/README.md) | `models/synthetic-default.fwm` |
//! | `builtin:config` | the default configuration (every key at its default) | `config/forewarn.toml` |
//!
//! # Fallback
//! The *default* relative paths ([`DEFAULT_ROBOT_FILE`], [`DEFAULT_MODEL_FILE`]) are read from
//! the working directory when they exist there (the repository root: an edited or refitted
//! file is used without a rebuild); when they do not, the embedded copy is used and an `info`
//! line says so. Any other path is read from disk or fails — a mistyped path never falls back
//! silently. An unknown `builtin:` name is an error listing the known ones.

use std::path::Path;

/// Prefix of the specs that name an embedded file.
pub const BUILTIN_PREFIX: &str = "builtin:";

/// Spec of the embedded UR5e DH robot file (the fallback of [`DEFAULT_ROBOT_FILE`]; the same
/// robot as `builtin:ur5e`, which is built from URDF).
pub const BUILTIN_ROBOT: &str = "builtin:ur5e-dh";
/// Every robot spec, for messages.
pub const KNOWN_ROBOTS: &str = "builtin:ur5e, builtin:panda, builtin:ur10e, builtin:ur5e-dh";
/// Spec of the embedded default model.
pub const BUILTIN_MODEL: &str = "builtin:synthetic-default";
/// Spec of the embedded default configuration.
pub const BUILTIN_CONFIG: &str = "builtin:config";

/// The default robot file, relative to the project root (falls back to [`BUILTIN_ROBOT`]).
pub const DEFAULT_ROBOT_FILE: &str = "models/robots/ur5e.toml";
/// The default model file, relative to the project root (falls back to [`BUILTIN_MODEL`]).
pub const DEFAULT_MODEL_FILE: &str = "models/synthetic-default.fwm";
/// The default configuration file, relative to the project root.
pub const DEFAULT_CONFIG_FILE: &str = "config/forewarn.toml";

/// `models/robots/ur5e.toml` as built into the binary.
pub const UR5E_TOML: &str = include_str!("../../../models/robots/ur5e.toml");
/// A robot built into the binary from a URDF and the TOML beside it
/// ([`crate::robot::urdf`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BuiltinUrdf {
    /// Its spec (`builtin:panda`).
    pub spec: &'static str,
    /// The URDF text.
    pub urdf: &'static str,
    /// The `.forewarn.toml` text (mounting in the cell, tool, plan seed, stopping data).
    pub beside: &'static str,
    /// The project files they were built from, for messages.
    pub urdf_file: &'static str,
    /// The beside file.
    pub beside_file: &'static str,
}

/// The URDF robots built into the binary.
pub const BUILTIN_URDF_ROBOTS: [BuiltinUrdf; 3] = [
    BuiltinUrdf {
        spec: "builtin:ur5e",
        urdf: include_str!("../../../models/robots/ur5e.urdf"),
        beside: include_str!("../../../models/robots/ur5e.forewarn.toml"),
        urdf_file: "models/robots/ur5e.urdf",
        beside_file: "models/robots/ur5e.forewarn.toml",
    },
    BuiltinUrdf {
        spec: "builtin:panda",
        urdf: include_str!("../../../models/robots/panda.urdf"),
        beside: include_str!("../../../models/robots/panda.forewarn.toml"),
        urdf_file: "models/robots/panda.urdf",
        beside_file: "models/robots/panda.forewarn.toml",
    },
    BuiltinUrdf {
        spec: "builtin:ur10e",
        urdf: include_str!("../../../models/robots/ur10e.urdf"),
        beside: include_str!("../../../models/robots/ur10e.forewarn.toml"),
        urdf_file: "models/robots/ur10e.urdf",
        beside_file: "models/robots/ur10e.forewarn.toml",
    },
];

/// The URDF robot built into the binary that `spec` names, if any.
pub fn urdf_robot(spec: &str) -> Option<&'static BuiltinUrdf> {
    BUILTIN_URDF_ROBOTS.iter().find(|b| b.spec == spec)
}

/// `config/forewarn.toml` as built into the binary.
pub const DEFAULT_CONFIG_TOML: &str = include_str!("../../../config/forewarn.toml");
/// `models/synthetic-default.fwm` as built into the binary.
pub static SYNTHETIC_DEFAULT_FWM: &[u8] = include_bytes!("../../../models/synthetic-default.fwm");

/// A `builtin:` spec that names nothing embedded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown built-in file `{spec}` (known: {known})")]
pub struct UnknownBuiltin {
    /// The spec given.
    pub spec: String,
    /// The specs of this kind that exist.
    pub known: &'static str,
}

/// Where a spec's bytes come from.
#[derive(Debug, PartialEq, Eq)]
pub enum Source<T: 'static + ?Sized> {
    /// Read the file at this path.
    File,
    /// The embedded copy, named by its `builtin:` spec.
    Builtin {
        /// The `builtin:` spec (for messages and provenance).
        spec: &'static str,
        /// The contents.
        data: &'static T,
    },
}

fn resolve<T: ?Sized>(
    spec: &Path,
    builtin: &'static str,
    default_file: &'static str,
    data: &'static T,
) -> Result<Source<T>, UnknownBuiltin> {
    let Some(s) = spec.to_str() else { return Ok(Source::File) };
    if s == builtin {
        return Ok(Source::Builtin { spec: builtin, data });
    }
    if s.starts_with(BUILTIN_PREFIX) {
        return Err(UnknownBuiltin { spec: s.to_string(), known: builtin });
    }
    if s == default_file && !spec.exists() {
        tracing::info!("{default_file} not found in the working directory; using the copy built into the binary ({builtin})");
        return Ok(Source::Builtin { spec: builtin, data });
    }
    Ok(Source::File)
}

/// The DH robot file a spec names: [`BUILTIN_ROBOT`], or [`DEFAULT_ROBOT_FILE`] when absent
/// from the working directory → the embedded text; any other path → [`Source::File`]. (The URDF
/// robots, [`urdf_robot`], are looked up before this by [`crate::robot::RobotModel::load`].)
///
/// # Errors
/// [`UnknownBuiltin`] for another `builtin:` name, listing every robot spec.
pub fn robot(spec: &Path) -> Result<Source<str>, UnknownBuiltin> {
    resolve(spec, BUILTIN_ROBOT, DEFAULT_ROBOT_FILE, UR5E_TOML).map_err(|e| UnknownBuiltin { known: KNOWN_ROBOTS, ..e })
}

/// The model file a spec names: [`BUILTIN_MODEL`], or [`DEFAULT_MODEL_FILE`] when absent from
/// the working directory → the embedded bytes; any other path → [`Source::File`]. (The model
/// spec `builtin:synthetic` of [`crate::run`] is handled there, before this.)
///
/// # Errors
/// [`UnknownBuiltin`] for another `builtin:` name.
pub fn model(spec: &Path) -> Result<Source<[u8]>, UnknownBuiltin> {
    resolve(spec, BUILTIN_MODEL, DEFAULT_MODEL_FILE, SYNTHETIC_DEFAULT_FWM)
}

/// The configuration a `--config` spec names: [`BUILTIN_CONFIG`] → the embedded text; any path
/// → [`Source::File`] (a configuration is optional, so there is no fallback).
///
/// # Errors
/// [`UnknownBuiltin`] for another `builtin:` name.
pub fn config(spec: &Path) -> Result<Source<str>, UnknownBuiltin> {
    match spec.to_str() {
        Some(BUILTIN_CONFIG) => Ok(Source::Builtin { spec: BUILTIN_CONFIG, data: DEFAULT_CONFIG_TOML }),
        Some(s) if s.starts_with(BUILTIN_PREFIX) => Err(UnknownBuiltin { spec: s.to_string(), known: BUILTIN_CONFIG }),
        _ => Ok(Source::File),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_specs_name_the_embedded_files_and_others_are_files() {
        assert!(matches!(robot(Path::new("builtin:ur5e-dh")), Ok(Source::Builtin { spec: BUILTIN_ROBOT, .. })));
        for spec in ["builtin:ur5e", "builtin:panda", "builtin:ur10e"] {
            assert_eq!(urdf_robot(spec).map(|b| b.spec), Some(spec));
        }
        assert!(urdf_robot("builtin:ur5e-dh").is_none() && urdf_robot("panda.urdf").is_none());
        assert!(matches!(model(Path::new("builtin:synthetic-default")), Ok(Source::Builtin { spec: BUILTIN_MODEL, .. })));
        assert!(matches!(config(Path::new("builtin:config")), Ok(Source::Builtin { spec: BUILTIN_CONFIG, .. })));
        assert_eq!(robot(Path::new("some/where/robot.toml")), Ok(Source::File));
        assert_eq!(config(Path::new("my.toml")), Ok(Source::File));
        let e = robot(Path::new("builtin:ur10")).unwrap_err();
        assert_eq!(
            e.to_string(),
            "unknown built-in file `builtin:ur10` (known: builtin:ur5e, builtin:panda, builtin:ur10e, builtin:ur5e-dh)"
        );
        assert!(model(Path::new("builtin:nope")).is_err());
        assert!(config(Path::new("builtin:nope")).is_err());
    }

    #[test]
    fn embedded_copies_are_the_project_files() {
        let root = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."));
        assert_eq!(std::fs::read_to_string(root.join(DEFAULT_ROBOT_FILE)).unwrap(), UR5E_TOML);
        assert_eq!(std::fs::read_to_string(root.join(DEFAULT_CONFIG_FILE)).unwrap(), DEFAULT_CONFIG_TOML);
        assert_eq!(std::fs::read(root.join(DEFAULT_MODEL_FILE)).unwrap(), SYNTHETIC_DEFAULT_FWM);
        for b in BUILTIN_URDF_ROBOTS {
            assert_eq!(std::fs::read_to_string(root.join(b.urdf_file)).unwrap(), b.urdf, "{}", b.spec);
            assert_eq!(std::fs::read_to_string(root.join(b.beside_file)).unwrap(), b.beside, "{}", b.spec);
        }
    }
}
