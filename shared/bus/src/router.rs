//! A Zenoh router, in-process or stand-alone.

use crate::{BusConfig, BusError};

/// A running router; dropping it (or [`Router::close`]) stops it.
pub struct Router {
    session: zenoh::Session,
    endpoints: Vec<String>,
}

impl Router {
    /// Starts a router listening on `cfg.listen` (default `tcp/127.0.0.1:7447`).
    pub async fn start(cfg: &BusConfig) -> Result<Router, BusError> {
        let zcfg = cfg.router_config()?;
        let session = zenoh::open(zcfg).await?;
        let endpoints = if cfg.listen.is_empty() {
            vec![crate::config::DEFAULT_ENDPOINT.into()]
        } else {
            cfg.listen.clone()
        };
        tracing::info!(?endpoints, "zenoh router started");
        Ok(Router { session, endpoints })
    }

    /// Starts a router on a free loopback port (embedded use).
    pub async fn start_local() -> Result<Router, BusError> {
        let ep = crate::free_local_endpoint().map_err(|e| BusError::Zenoh(e.to_string()))?;
        Router::start(&BusConfig {
            listen: vec![ep],
            ..Default::default()
        })
        .await
    }

    /// The endpoints it listens on.
    pub fn endpoints(&self) -> &[String] {
        &self.endpoints
    }

    /// The first endpoint, for clients to connect to.
    pub fn endpoint(&self) -> &str {
        &self.endpoints[0]
    }

    /// A bus on the router's own session, for a service living in the
    /// router's process (`rummage serve … --host-router`, the task planner
    /// of `rummage up`): what it sends and receives goes straight between
    /// the router and the other sessions, without a second session in the
    /// process and a loopback hop to the router and back. Closing the bus
    /// stops the router.
    pub fn bus(&self, cell: &str) -> Result<crate::Bus, BusError> {
        crate::Bus::on_session(self.session.clone(), cell)
    }

    /// Stops the router.
    pub async fn close(self) -> Result<(), BusError> {
        self.session.close().await?;
        Ok(())
    }
}
