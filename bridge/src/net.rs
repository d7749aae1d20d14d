//! The bridge's Zenoh session: mode, endpoints and the settings that make a dead peer
//! show at once and a lost link come back by itself.

use std::str::FromStr;
use zenoh::Wait;

/// The default endpoint: loopback only (nothing leaves the machine unless asked).
pub const DEFAULT_LISTEN: &str = "tcp/127.0.0.1:7447";

/// Zenoh's role for this bridge.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Mode {
    /// Talks to other peers directly (two bridges, a Python client in peer mode).
    Peer,
    /// Talks through a router only.
    Client,
    /// Routes for clients (e.g. the Zenoh–ROS 2 DDS bridge or ROS 2 tools connecting as
    /// clients).
    Router,
}

impl Mode {
    fn name(self) -> &'static str {
        match self {
            Mode::Peer => "peer",
            Mode::Client => "client",
            Mode::Router => "router",
        }
    }
}

/// Where the session listens and connects.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Network {
    /// Zenoh mode.
    pub mode: Mode,
    /// Endpoints to listen on (`tcp/HOST:PORT`).
    pub listen: Vec<String>,
    /// Endpoints to connect to, retried for ever (a lost link is re-established).
    pub connect: Vec<String>,
    /// Zenoh's multicast scouting (off: peers find each other only through the endpoints).
    pub multicast_scouting: bool,
}

/// Why the session did not open.
#[derive(Debug, thiserror::Error)]
pub enum NetworkError {
    /// An endpoint does not parse.
    #[error("--{option} {endpoint:?}: not a Zenoh endpoint ({why}); e.g. tcp/127.0.0.1:7447")]
    Endpoint {
        /// `listen` or `connect`.
        option: &'static str,
        /// What was given.
        endpoint: String,
        /// Zenoh's reason.
        why: String,
    },
    /// An endpoint names a transport this build lacks.
    #[error("--{option} {endpoint:?}: transport {protocol:?} is not built in (this bridge speaks tcp only)")]
    Transport {
        /// `listen` or `connect`.
        option: &'static str,
        /// What was given.
        endpoint: String,
        /// Its protocol.
        protocol: String,
    },
    /// Zenoh refused the configuration or could not open (a listen endpoint that cannot
    /// be bound lands here).
    #[error("cannot open the Zenoh session ({what}): {why}")]
    Open {
        /// listen endpoints, or the setting.
        what: String,
        /// Zenoh's reason.
        why: String,
    },
}

impl Network {
    /// The Zenoh configuration: the mode, the endpoints, retries every 100 ms up to
    /// 500 ms, a 1 s lease (a silent peer is dropped after 1 s, a closed connection at
    /// once), no multicast scouting unless asked.
    pub fn config(&self) -> Result<zenoh::Config, NetworkError> {
        for (option, list) in [("listen", &self.listen), ("connect", &self.connect)] {
            for e in list {
                let parsed =
                    zenoh::config::EndPoint::from_str(e).map_err(|why| NetworkError::Endpoint {
                        option,
                        endpoint: e.clone(),
                        why: one_line(&why.to_string()),
                    })?;
                let protocol = parsed.protocol().as_str().to_string();
                if protocol != "tcp" {
                    return Err(NetworkError::Transport {
                        option,
                        endpoint: e.clone(),
                        protocol,
                    });
                }
            }
        }
        let json = |v: &[String]| serde_json::to_string(v).unwrap_or_else(|_| "[]".into());
        let settings: [(&str, String); 9] = [
            ("mode", format!("{:?}", self.mode.name())),
            ("listen/endpoints", json(&self.listen)),
            ("connect/endpoints", json(&self.connect)),
            ("connect/exit_on_failure", "false".into()),
            ("connect/timeout_ms", "-1".into()),
            (
                "connect/retry",
                "{period_init_ms: 100, period_max_ms: 500, period_increase_factor: 2}".into(),
            ),
            (
                "scouting/multicast/enabled",
                self.multicast_scouting.to_string(),
            ),
            ("transport/link/tx/lease", "1000".into()),
            ("transport/link/tx/keep_alive", "4".into()),
        ];
        let mut config = zenoh::Config::default();
        for (key, value) in settings {
            config
                .insert_json5(key, &value)
                .map_err(|e| NetworkError::Open {
                    what: format!("{key} = {value}"),
                    why: one_line(&e.to_string()),
                })?;
        }
        Ok(config)
    }

    /// Opens the session (binding the listen endpoints now: one that cannot be bound is
    /// an error here, before anything else starts).
    pub fn open(&self) -> Result<zenoh::Session, NetworkError> {
        let config = self.config()?;
        zenoh::open(config).wait().map_err(|e| NetworkError::Open {
            what: if self.listen.is_empty() {
                "no listen endpoint".into()
            } else {
                format!("listening on {}", self.listen.join(", "))
            },
            why: one_line(&e.to_string()),
        })
    }
}

/// Zenoh's error text on one line, without the source location Zenoh appends
/// (` at /path/file.rs:86.`).
fn one_line(s: &str) -> String {
    let s = match s.find(" at /") {
        Some(k) => &s[..k],
        None => s,
    };
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn net(listen: &[&str]) -> Network {
        Network {
            mode: Mode::Peer,
            listen: listen.iter().map(|s| s.to_string()).collect(),
            connect: vec![],
            multicast_scouting: false,
        }
    }

    #[test]
    fn endpoints_that_do_not_parse_or_lack_a_transport_are_named() {
        let e = net(&["127.0.0.1:7447"]).config().unwrap_err().to_string();
        assert!(e.contains("--listen \"127.0.0.1:7447\""), "{e}");
        let e = net(&["udp/127.0.0.1:7447"])
            .config()
            .unwrap_err()
            .to_string();
        assert!(e.contains("transport \"udp\""), "{e}");
        assert!(net(&[DEFAULT_LISTEN]).config().is_ok());
    }
}
