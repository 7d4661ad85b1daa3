//! The bridge's zenoh configuration: the shipped file, the endpoints from the command line,
//! and `KEY:JSON5` overrides.
//!
//! Input → output: [`SessionOptions`] → a checked [`zenoh::Config`]. Called by
//! [`crate::bridge::Bridge::open`], the monitor and the tests.
//!
//! The default configuration is `config/zenoh-bridge.json5`, built into the binary: a
//! **router** listening on loopback only (`tcp/127.0.0.1:7447`), no multicast scouting, and
//! the access control that denies every remote session's puts and deletes on `**/hazard`,
//! `**/prediction` and `**/bridge/**` and its liveliness tokens there (docs/threat-model.md,
//! "The network path"). `config/zenoh-bridge-tls.json5` is the same on mutual TLS.

use std::path::PathBuf;

/// The built-in configuration (`config/zenoh-bridge.json5`).
pub const DEFAULT_CONFIG: &str = include_str!("../../../config/zenoh-bridge.json5");

/// The default listen endpoint: loopback only.
pub const DEFAULT_LISTEN: &str = "tcp/127.0.0.1:7447";

/// How a session is configured.
#[derive(Debug, Clone, Default)]
pub struct SessionOptions {
    /// A zenoh JSON5 file instead of the built-in configuration.
    pub config_file: Option<PathBuf>,
    /// `mode` (`router`, `peer`, `client`); `None` keeps the file's.
    pub mode: Option<String>,
    /// Endpoints to listen on; empty keeps the file's.
    pub listen: Vec<String>,
    /// Endpoints to connect to; empty keeps the file's.
    pub connect: Vec<String>,
    /// `KEY:JSON5` overrides (as zenohd's `--cfg`), applied last.
    pub overrides: Vec<String>,
}

/// The configuration could not be built.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file or the built-in text did not parse.
    #[error("zenoh config {origin}: {message}")]
    Parse {
        /// File name or `builtin`.
        origin: String,
        /// zenoh's message.
        message: String,
    },
    /// An override is not `KEY:JSON5` or was refused by zenoh.
    #[error("zenoh config override `{0}`: {1}")]
    Override(String, String),
    /// An endpoint string was refused.
    #[error("zenoh endpoint `{0}`: {1}")]
    Endpoint(String, String),
}

fn json_list(items: &[String]) -> String {
    serde_json::to_string(items).unwrap_or_else(|_| "[]".into())
}

impl SessionOptions {
    /// Builds the configuration (module doc).
    ///
    /// # Errors
    /// [`ConfigError`] naming the file, key or endpoint.
    pub fn build(&self) -> Result<zenoh::Config, ConfigError> {
        let mut config = match &self.config_file {
            Some(path) => zenoh::Config::from_file(path)
                .map_err(|e| ConfigError::Parse { origin: path.display().to_string(), message: e.to_string() })?,
            None => zenoh::Config::from_json5(DEFAULT_CONFIG)
                .map_err(|e| ConfigError::Parse { origin: "builtin".into(), message: e.to_string() })?,
        };
        if let Some(mode) = &self.mode {
            config
                .insert_json5("mode", &format!("{mode:?}"))
                .map_err(|e| ConfigError::Override(format!("mode:{mode}"), e.to_string()))?;
        }
        for (key, list) in [("listen/endpoints", &self.listen), ("connect/endpoints", &self.connect)] {
            if list.is_empty() {
                continue;
            }
            for e in list {
                e.parse::<zenoh::config::EndPoint>().map_err(|err| ConfigError::Endpoint(e.clone(), err.to_string()))?;
            }
            config.insert_json5(key, &json_list(list)).map_err(|e| ConfigError::Override(key.into(), e.to_string()))?;
        }
        for o in &self.overrides {
            let (key, value) = o.split_once(':').ok_or_else(|| ConfigError::Override(o.clone(), "expected KEY:JSON5".into()))?;
            config.insert_json5(key, value).map_err(|e| ConfigError::Override(o.clone(), e.to_string()))?;
        }
        Ok(config)
    }
}

/// A client configuration for trackers, monitors and tests: `mode: client`, no scouting,
/// connect to `endpoints`.
///
/// # Errors
/// [`ConfigError`] on a bad endpoint or override.
pub fn client(endpoints: &[String], overrides: &[String]) -> Result<zenoh::Config, ConfigError> {
    let mut config = zenoh::Config::default();
    let set = |c: &mut zenoh::Config, k: &str, v: &str| {
        c.insert_json5(k, v).map_err(|e| ConfigError::Override(k.into(), e.to_string()))
    };
    set(&mut config, "mode", "\"client\"")?;
    set(&mut config, "scouting/multicast/enabled", "false")?;
    for e in endpoints {
        e.parse::<zenoh::config::EndPoint>().map_err(|err| ConfigError::Endpoint(e.clone(), err.to_string()))?;
    }
    set(&mut config, "connect/endpoints", &json_list(endpoints))?;
    for o in overrides {
        let (key, value) = o.split_once(':').ok_or_else(|| ConfigError::Override(o.clone(), "expected KEY:JSON5".into()))?;
        config.insert_json5(key, value).map_err(|e| ConfigError::Override(o.clone(), e.to_string()))?;
    }
    Ok(config)
}
