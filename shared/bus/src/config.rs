//! Connection settings → `zenoh::Config`.

use crate::BusError;
use rummage_msgs::keys::{segment, DEFAULT_CELL};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// The default router endpoint.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";

/// How to reach the Zenoh network.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BusConfig {
    /// Router endpoints to connect to (client mode), e.g. `tcp/10.0.0.2:7447`.
    pub connect: Vec<String>,
    /// Endpoints to listen on (router mode only).
    pub listen: Vec<String>,
    /// Optional Zenoh json5 configuration file, applied first; the fields
    /// above and the mode then override it.
    pub zenoh_config: Option<PathBuf>,
    /// Work-cell name: every key is under `rummage/<cell>/`.
    pub cell: String,
}

impl Default for BusConfig {
    fn default() -> Self {
        BusConfig {
            connect: vec![DEFAULT_ENDPOINT.into()],
            listen: Vec::new(),
            zenoh_config: None,
            cell: DEFAULT_CELL.into(),
        }
    }
}

fn json_list(v: &[String]) -> String {
    serde_json::to_string(v).unwrap_or_else(|_| "[]".into())
}

impl BusConfig {
    /// A client of the router at `endpoint`.
    pub fn client_of(endpoint: &str, cell: &str) -> Self {
        BusConfig {
            connect: vec![endpoint.into()],
            cell: cell.into(),
            ..Default::default()
        }
    }

    fn base(&self) -> Result<zenoh::Config, BusError> {
        segment(&self.cell).map_err(|e| BusError::Config {
            origin: "cell".into(),
            reason: e.to_string(),
        })?;
        match &self.zenoh_config {
            Some(path) => zenoh::Config::from_file(path).map_err(|e| BusError::Config {
                origin: path.display().to_string(),
                reason: e.to_string(),
            }),
            None => Ok(zenoh::Config::default()),
        }
    }

    fn set(cfg: &mut zenoh::Config, key: &str, value: &str) -> Result<(), BusError> {
        cfg.insert_json5(key, value).map_err(|e| BusError::Config {
            origin: key.into(),
            reason: e.to_string(),
        })
    }

    /// The client-mode configuration (multicast scouting off).
    pub fn client_config(&self) -> Result<zenoh::Config, BusError> {
        let mut cfg = self.base()?;
        Self::set(&mut cfg, "mode", "\"client\"")?;
        Self::set(&mut cfg, "scouting/multicast/enabled", "false")?;
        if !self.connect.is_empty() {
            Self::set(&mut cfg, "connect/endpoints", &json_list(&self.connect))?;
        }
        Ok(cfg)
    }

    /// The router-mode configuration listening on `listen` (multicast scouting off).
    pub fn router_config(&self) -> Result<zenoh::Config, BusError> {
        let mut cfg = self.base()?;
        Self::set(&mut cfg, "mode", "\"router\"")?;
        Self::set(&mut cfg, "scouting/multicast/enabled", "false")?;
        let listen = if self.listen.is_empty() {
            vec![DEFAULT_ENDPOINT.to_string()]
        } else {
            self.listen.clone()
        };
        Self::set(&mut cfg, "listen/endpoints", &json_list(&listen))?;
        // A router connects to nothing unless told to.
        Self::set(
            &mut cfg,
            "connect/endpoints",
            &json_list(&self.connect_for_router()),
        )?;
        Ok(cfg)
    }

    fn connect_for_router(&self) -> Vec<String> {
        if self.connect == [DEFAULT_ENDPOINT.to_string()] {
            Vec::new()
        } else {
            self.connect.clone()
        }
    }
}

/// A free loopback TCP endpoint (`tcp/127.0.0.1:<port>`), for embedded routers and tests.
pub fn free_local_endpoint() -> std::io::Result<String> {
    let l = std::net::TcpListener::bind("127.0.0.1:0")?;
    Ok(format!("tcp/127.0.0.1:{}", l.local_addr()?.port()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_cell_is_a_config_error() {
        let c = BusConfig {
            cell: "a/b".into(),
            ..Default::default()
        };
        assert!(matches!(c.client_config(), Err(BusError::Config { .. })));
    }

    #[test]
    fn missing_zenoh_file_names_the_file() {
        let c = BusConfig {
            zenoh_config: Some("/nonexistent/z.json5".into()),
            ..Default::default()
        };
        let e = c.client_config().unwrap_err().to_string();
        assert!(e.contains("/nonexistent/z.json5"), "{e}");
    }

    #[test]
    fn client_mode_and_endpoints() {
        let c = BusConfig::client_of("tcp/127.0.0.1:17447", "c1");
        let cfg = c.client_config().unwrap();
        let s = format!("{cfg}");
        assert!(s.contains("client") && s.contains("17447"), "{s}");
    }
}
