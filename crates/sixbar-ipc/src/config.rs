//! Instance names, the iceoryx2 prefix and the service names derived from them.

use crate::Channel;
use iceoryx2::config::Config;
use iceoryx2::prelude::{FileName, SemanticString};
use std::fmt;

/// Environment variable that sets the iceoryx2 file prefix when no `--prefix` is given.
pub const PREFIX_ENV: &str = "SIXBAR_IOX2_PREFIX";

/// iceoryx2's own default prefix: tools that know nothing of sixbar (`iox2`, the Python
/// package with its default config) see our services.
pub const DEFAULT_PREFIX: &str = "iox2_";

/// A bad instance name or prefix.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ConfigError {
    /// The instance name is empty, too long, or has characters other than `[A-Za-z0-9_-]`.
    #[error("invalid instance name {0:?}: use 1-40 characters of A-Z a-z 0-9 _ -")]
    Instance(String),
    /// The prefix is empty, too long, or has characters other than `[A-Za-z0-9_.-]`.
    #[error("invalid iceoryx2 prefix {0:?}: use 1-32 characters of A-Z a-z 0-9 _ . -")]
    Prefix(String),
}

fn valid(s: &str, max: usize, extra: &[char]) -> bool {
    !s.is_empty()
        && s.len() <= max
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || extra.contains(&c))
}

/// The name of one running robot (a plant, its firmware and their observers). Two instances
/// never share a service.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct InstanceName(String);

impl InstanceName {
    /// Validates `name`: 1-40 characters of `[A-Za-z0-9_-]`.
    pub fn new(name: &str) -> Result<Self, ConfigError> {
        if valid(name, 40, &['_', '-']) {
            Ok(Self(name.to_owned()))
        } else {
            Err(ConfigError::Instance(name.to_owned()))
        }
    }

    /// The name.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl fmt::Display for InstanceName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::str::FromStr for InstanceName {
    type Err = ConfigError;
    fn from_str(s: &str) -> Result<Self, ConfigError> {
        Self::new(s)
    }
}

/// Where a process finds its peers: the instance name and the iceoryx2 file prefix.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct IpcConfig {
    instance: InstanceName,
    prefix: String,
}

impl IpcConfig {
    /// Instance `instance` with the prefix from [`PREFIX_ENV`], or iceoryx2's default.
    pub fn new(instance: &str) -> Result<Self, ConfigError> {
        let prefix = std::env::var(PREFIX_ENV).unwrap_or_else(|_| DEFAULT_PREFIX.to_owned());
        Self::with_prefix(instance, &prefix)
    }

    /// Instance `instance` with an explicit prefix (1-32 characters of `[A-Za-z0-9_.-]`). Every
    /// file iceoryx2 creates (under `/dev/shm` and `/tmp/iceoryx2`) starts with it.
    pub fn with_prefix(instance: &str, prefix: &str) -> Result<Self, ConfigError> {
        let instance = InstanceName::new(instance)?;
        if !valid(prefix, 32, &['_', '.', '-']) {
            return Err(ConfigError::Prefix(prefix.to_owned()));
        }
        Ok(Self {
            instance,
            prefix: prefix.to_owned(),
        })
    }

    /// Like [`IpcConfig::with_prefix`] when `prefix` is given, else [`IpcConfig::new`].
    pub fn from_args(instance: &str, prefix: Option<&str>) -> Result<Self, ConfigError> {
        match prefix {
            Some(p) => Self::with_prefix(instance, p),
            None => Self::new(instance),
        }
    }

    /// The instance name.
    pub fn instance(&self) -> &InstanceName {
        &self.instance
    }

    /// The iceoryx2 file prefix.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// The service name of `channel`: `sixbar/<instance>/<channel>`.
    pub fn service_name(&self, channel: Channel) -> String {
        format!("sixbar/{}/{}", self.instance, channel.name())
    }

    /// The iceoryx2 configuration: the global one (a user's `iceoryx2.toml` is honoured) with
    /// our prefix.
    pub fn iceoryx2_config(&self) -> Result<Config, ConfigError> {
        crate::endpoint::init_logging();
        let mut config = Config::global_config().clone();
        config.global.prefix = FileName::new(self.prefix.as_bytes())
            .map_err(|_| ConfigError::Prefix(self.prefix.clone()))?;
        Ok(config)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_validated() {
        assert!(InstanceName::new("default").is_ok());
        assert!(InstanceName::new("test-42_a").is_ok());
        for bad in ["", "a/b", "a b", "ä", &"x".repeat(41)] {
            assert_eq!(
                InstanceName::new(bad),
                Err(ConfigError::Instance(bad.to_owned()))
            );
        }
        assert!(IpcConfig::with_prefix("a", "sixbar_t1.").is_ok());
        assert!(matches!(
            IpcConfig::with_prefix("a", "a/b"),
            Err(ConfigError::Prefix(_))
        ));
        assert!(matches!(
            IpcConfig::with_prefix("a", ""),
            Err(ConfigError::Prefix(_))
        ));
    }

    #[test]
    fn service_names_carry_the_instance() {
        let c = IpcConfig::with_prefix("left", "px_").unwrap();
        assert_eq!(c.service_name(Channel::Command), "sixbar/left/command");
        assert_eq!(c.service_name(Channel::Telemetry), "sixbar/left/telemetry");
        assert_eq!(
            c.service_name(Channel::OperatorAck),
            "sixbar/left/operator_ack"
        );
        assert_eq!(
            c.iceoryx2_config().unwrap().global.prefix.as_bytes(),
            b"px_"
        );
    }
}
