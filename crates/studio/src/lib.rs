//! armctl-studio: `armctl studio`, a local web server with one page on which a control engineer changes the
//! scenario (controller, gains, arm, reference, initial state, horizon, effects) and sees the arm, the error curves
//! and the certificate answer at once.
//!
//! * [`Studio::bind`] takes the scenario and the [`StudioOptions`] and opens the socket (127.0.0.1 by default);
//!   [`Studio::url`] is the address to open, with the session's random token in it. [`Studio::serve`] blocks;
//!   [`Studio::spawn`] serves from a background thread (tests, benchmarks).
//! * Every request must carry the token (the `token` query parameter or the `X-Armctl-Token` header) and a `Host`
//!   header naming the server itself; a request with an `Origin` must come from the page itself (DNS rebinding and
//!   cross-site requests are refused). Bodies are limited to [`MAX_BODY`] bytes.
//! * The page sends the scenario as JSON (the shape of the TOML file); the server turns it into TOML text and reads it
//!   exactly as `armctl run` reads a file, so errors are the CLI's own, naming the key, and "Save scenario" hands
//!   back that very text ([`api`] has the routes and the response shapes).
//! * Each run has a wall-clock budget ([`StudioOptions::run_timeout`]) and reports its progress; a newer request
//!   from the same page stops the older one (see [`armctl_sim::watch`]). Simulations run on at most
//!   [`StudioOptions::workers`] threads; at most [`MAX_QUEUE`] more wait, further requests are refused as busy.
//! * Nothing is written to disk except on an explicit export, and then only under [`StudioOptions::out_dir`].

// `!(x > 0.0)` is the NaN-rejecting form of `x <= 0.0`, used on purpose in input checks.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod api;
mod guard;
mod page;

use armctl_scenario::{Scenario, ScenarioError};
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

/// Largest request body accepted (bytes): a scenario with 7 x 7 gain matrices is about 4 KB.
pub const MAX_BODY: usize = 256 * 1024;

/// Requests that may wait for a simulation worker before the server answers "busy" (HTTP 503).
pub const MAX_QUEUE: usize = 256;

/// Default wall-clock budget of one simulation (s).
pub const DEFAULT_RUN_TIMEOUT_S: f64 = 30.0;

/// Longest horizon the studio certifies (s): the certificate's trajectory constants sample the reference every
/// 5 us, so a long horizon is a job for `armctl certify`.
pub const MAX_CERTIFY_HORIZON_S: f64 = 60.0;

/// How the server is set up.
#[derive(Debug, Clone, PartialEq)]
pub struct StudioOptions {
    /// Address to listen on (default 127.0.0.1; anything else is reachable from other machines).
    pub host: IpAddr,
    /// Port (0: any free port).
    pub port: u16,
    /// Where "Export report" writes (`<out_dir>/<scenario name>/`).
    pub out_dir: PathBuf,
    /// Wall-clock budget of one simulation.
    pub run_timeout: Duration,
    /// Simulations running at once (at least 1).
    pub workers: usize,
    /// The session token (default: 128 random bits in hex). Tests fix it.
    pub token: Option<String>,
}

impl Default for StudioOptions {
    fn default() -> Self {
        Self {
            host: IpAddr::V4(Ipv4Addr::LOCALHOST),
            port: 0,
            out_dir: PathBuf::from("out/studio"),
            run_timeout: Duration::from_secs_f64(DEFAULT_RUN_TIMEOUT_S),
            workers: std::thread::available_parallelism().map_or(2, |n| n.get()),
            token: None,
        }
    }
}

/// Errors of starting or running the server.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum StudioError {
    /// The socket could not be opened.
    #[error("cannot listen on {addr}: {source}")]
    Bind {
        /// The address asked for.
        addr: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The scenario the studio starts from is invalid.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// An option is out of range.
    #[error("`{key}`: {reason}")]
    Option {
        /// The option (`--workers`, `--run-timeout`, `--token`).
        key: String,
        /// Why.
        reason: String,
    },
    /// The server's runtime could not start or the server failed.
    #[error("the studio server failed: {0}")]
    Io(std::io::Error),
}

/// A bound, not yet serving studio.
pub struct Studio {
    listener: std::net::TcpListener,
    state: Arc<api::State>,
    url: String,
    addr: SocketAddr,
}

impl Studio {
    /// Checks `scenario` (it must build) and the options, opens the socket and draws the session token.
    ///
    /// # Errors
    /// [`StudioError::Scenario`] when the scenario does not build, [`StudioError::Option`] for bad options,
    /// [`StudioError::Bind`] when the address cannot be used.
    pub fn bind(scenario: Scenario, opts: StudioOptions) -> Result<Self, StudioError> {
        if opts.workers == 0 || opts.workers > 256 {
            return Err(StudioError::Option {
                key: "--workers".into(),
                reason: format!("must be 1 to 256, got {}", opts.workers),
            });
        }
        let secs = opts.run_timeout.as_secs_f64();
        if !(secs > 0.0 && secs <= 3600.0) {
            return Err(StudioError::Option {
                key: "--run-timeout".into(),
                reason: format!("must be more than 0 and at most 3600 s, got {secs} s"),
            });
        }
        let token = match &opts.token {
            Some(t) => {
                if t.len() < 16 || t.len() > 128 || !t.chars().all(|c| c.is_ascii_alphanumeric()) {
                    return Err(StudioError::Option {
                        key: "--token".into(),
                        reason: "must be 16 to 128 letters and digits".into(),
                    });
                }
                t.clone()
            }
            None => guard::random_token(),
        };
        let addr = SocketAddr::new(opts.host, opts.port);
        let listener = std::net::TcpListener::bind(addr).map_err(|source| StudioError::Bind {
            addr: addr.to_string(),
            source,
        })?;
        let addr = listener.local_addr().map_err(StudioError::Io)?;
        listener.set_nonblocking(true).map_err(StudioError::Io)?;
        let state = api::State::new(scenario, &opts, token, addr)?;
        let host = match addr.ip() {
            IpAddr::V6(ip) => format!("[{ip}]"),
            IpAddr::V4(ip) => ip.to_string(),
        };
        let url = format!("http://{host}:{}/?token={}", addr.port(), state.token);
        Ok(Self {
            listener,
            state: Arc::new(state),
            url,
            addr,
        })
    }

    /// The page's address, with the token.
    pub fn url(&self) -> &str {
        &self.url
    }

    /// The socket address the server listens on.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The session token every request must carry.
    pub fn token(&self) -> &str {
        &self.state.token
    }

    /// Serves until the process ends.
    ///
    /// # Errors
    /// [`StudioError::Io`] when the runtime cannot start or the socket fails.
    pub fn serve(self) -> Result<(), StudioError> {
        self.serve_until(std::future::pending())
    }

    fn serve_until(
        self,
        shutdown: impl std::future::Future<Output = ()> + Send + 'static,
    ) -> Result<(), StudioError> {
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .max_blocking_threads(self.state.workers + 2)
            .enable_io()
            .enable_time()
            .build()
            .map_err(StudioError::Io)?;
        let app = api::router(self.state.clone());
        runtime.block_on(async move {
            let listener =
                tokio::net::TcpListener::from_std(self.listener).map_err(StudioError::Io)?;
            axum::serve(listener, app)
                .with_graceful_shutdown(shutdown)
                .await
                .map_err(StudioError::Io)
        })
    }

    /// Serves from a background thread until [`Running::stop`] (or its drop).
    pub fn spawn(self) -> Running {
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let url = self.url.clone();
        let addr = self.addr;
        let token = self.state.token.clone();
        let thread = std::thread::spawn(move || {
            self.serve_until(async move {
                let _ = rx.await;
            })
        });
        Running {
            url,
            addr,
            token,
            shutdown: Some(tx),
            thread: Some(thread),
        }
    }
}

/// A studio serving from a background thread.
pub struct Running {
    url: String,
    addr: SocketAddr,
    token: String,
    shutdown: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<Result<(), StudioError>>>,
}

impl Running {
    /// The page's address, with the token.
    pub fn url(&self) -> &str {
        &self.url
    }

    /// The socket address.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The session token.
    pub fn token(&self) -> &str {
        &self.token
    }

    /// Stops the server and waits for it (simulations in flight finish first).
    ///
    /// # Errors
    /// The server's own error, if it failed.
    pub fn stop(mut self) -> Result<(), StudioError> {
        self.shutdown_now()
    }

    fn shutdown_now(&mut self) -> Result<(), StudioError> {
        if let Some(tx) = self.shutdown.take() {
            let _ = tx.send(());
        }
        match self.thread.take() {
            Some(t) => t.join().unwrap_or_else(|_| {
                Err(StudioError::Io(std::io::Error::other(
                    "the server thread panicked",
                )))
            }),
            None => Ok(()),
        }
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        let _ = self.shutdown_now();
    }
}
