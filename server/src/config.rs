//! Command line and environment configuration ([`ServerConfig`], [`Limits`]).

use clap::{Args, Parser, ValueEnum};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

/// Serves scenes, trained models and the built Scene Transformer app.
///
/// Every option can also be set by the environment variable named beside it; repeatable
/// directories are separated by `:` there (SCENE_TRANSFORMER_SCENES=/data/a:/data/b).
#[derive(Clone, Debug, Parser)]
#[command(name = "server", version, about)]
pub struct ServerConfig {
    /// Address to listen on.
    #[arg(long, env = "SCENE_TRANSFORMER_ADDR", default_value = "127.0.0.1:8080")]
    pub addr: SocketAddr,
    /// A directory of scene files (`.scene` binary or `.json`, beside an optional `index.json`)
    /// to serve beside the embedded defaults. Repeatable.
    #[arg(long = "scenes", value_name = "DIR", env = "SCENE_TRANSFORMER_SCENES", value_delimiter = ':')]
    pub scenes: Vec<PathBuf>,
    /// A directory of models (`<id>.stw` weights + `<id>.card.json` card) to serve beside the
    /// embedded defaults. Repeatable.
    #[arg(long = "models", value_name = "DIR", env = "SCENE_TRANSFORMER_MODELS", value_delimiter = ':')]
    pub models: Vec<PathBuf>,
    /// Serve only the models of `--models`, not the embedded defaults (so that a directory may
    /// serve the default ids: the release bundle's f16 copies, `scripts/run-app.sh --release`).
    #[arg(long, env = "SCENE_TRANSFORMER_NO_DEFAULT_MODELS")]
    pub no_default_models: bool,
    /// The built app (Trunk's output directory). `--app` is an alias.
    /// An evaluation report to serve (`scene-transformer eval --report DIR`): the app lists its
    /// scenes worst first and opens them with the stored futures; its scenes join the served ones.
    #[arg(long = "reports", value_name = "DIR", env = "SCENE_TRANSFORMER_REPORTS")]
    pub reports: Option<PathBuf>,
    #[arg(
        long = "static",
        alias = "app",
        env = "SCENE_TRANSFORMER_STATIC",
        value_name = "DIR",
        default_value = "dist"
    )]
    pub static_dir: PathBuf,
    /// Refuse to start when any scene or model file, or a named directory, is rejected (the
    /// default is to serve what is valid and list the rest).
    #[arg(long, env = "SCENE_TRANSFORMER_STRICT")]
    pub strict: bool,
    /// Log format: human-readable lines or one JSON object per event.
    #[arg(long, env = "SCENE_TRANSFORMER_LOG_FORMAT", value_enum, default_value_t = LogFormat::Text)]
    pub log_format: LogFormat,
    #[command(flatten)]
    pub limits: Limits,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum LogFormat {
    Text,
    Json,
}

/// What one client may ask of the server, and how long anything may take.
#[derive(Clone, Debug, Args)]
pub struct Limits {
    /// Requests handled at once; more wait for a slot (within the request timeout).
    #[arg(long, env = "SCENE_TRANSFORMER_CONCURRENCY", default_value_t = Limits::DEFAULT.concurrency)]
    pub concurrency: usize,
    /// Open connections at once; more wait to be accepted.
    #[arg(long, env = "SCENE_TRANSFORMER_MAX_CONNECTIONS", default_value_t = Limits::DEFAULT.max_connections)]
    pub max_connections: usize,
    /// Longest a request may take from arrival to response headers, waiting for a slot included
    /// (then 503), in milliseconds.
    #[arg(long, env = "SCENE_TRANSFORMER_REQUEST_TIMEOUT_MS", default_value_t = Limits::DEFAULT.request_timeout_ms)]
    pub request_timeout_ms: u64,
    /// Longest a client may take to send a request's headers before the connection is closed, in
    /// milliseconds.
    #[arg(long, env = "SCENE_TRANSFORMER_HEADER_TIMEOUT_MS", default_value_t = Limits::DEFAULT.header_read_timeout_ms)]
    pub header_read_timeout_ms: u64,
    /// Longest graceful shutdown waits for in-flight requests, in milliseconds.
    #[arg(long, env = "SCENE_TRANSFORMER_SHUTDOWN_TIMEOUT_MS", default_value_t = Limits::DEFAULT.shutdown_timeout_ms)]
    pub shutdown_timeout_ms: u64,
    /// Longest request URI (path and query), in bytes (then 414).
    #[arg(long, env = "SCENE_TRANSFORMER_MAX_URI_BYTES", default_value_t = Limits::DEFAULT.max_uri_bytes)]
    pub max_uri_bytes: usize,
    /// Largest total of request header names and values, in bytes (then 431).
    #[arg(long, env = "SCENE_TRANSFORMER_MAX_HEADER_BYTES", default_value_t = Limits::DEFAULT.max_header_bytes)]
    pub max_header_bytes: usize,
    /// Most request headers (then 431).
    #[arg(long, env = "SCENE_TRANSFORMER_MAX_HEADERS", default_value_t = Limits::DEFAULT.max_headers)]
    pub max_headers: usize,
    /// Largest declared request body, in bytes (then 413). No route reads a body.
    #[arg(long, env = "SCENE_TRANSFORMER_MAX_BODY_BYTES", default_value_t = Limits::DEFAULT.max_body_bytes)]
    pub max_body_bytes: usize,
}

impl Limits {
    pub const DEFAULT: Limits = Limits {
        concurrency: 256,
        max_connections: 4096,
        request_timeout_ms: 30_000,
        header_read_timeout_ms: 10_000,
        shutdown_timeout_ms: 30_000,
        max_uri_bytes: 8 * 1024,
        max_header_bytes: 16 * 1024,
        max_headers: 64,
        max_body_bytes: 4 * 1024,
    };

    pub fn request_timeout(&self) -> Duration {
        Duration::from_millis(self.request_timeout_ms)
    }

    pub fn header_read_timeout(&self) -> Duration {
        Duration::from_millis(self.header_read_timeout_ms)
    }

    pub fn shutdown_timeout(&self) -> Duration {
        Duration::from_millis(self.shutdown_timeout_ms)
    }
}

impl Default for Limits {
    fn default() -> Self {
        Limits::DEFAULT
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flags_parse_with_the_app_alias_and_repeated_directories() {
        let c = ServerConfig::try_parse_from([
            "server",
            "--app",
            "web",
            "--scenes",
            "a",
            "--scenes",
            "b:c",
            "--models",
            "m",
            "--strict",
            "--concurrency",
            "8",
        ])
        .unwrap();
        assert_eq!(c.static_dir, PathBuf::from("web"));
        assert_eq!(c.scenes, [PathBuf::from("a"), PathBuf::from("b"), PathBuf::from("c")]);
        assert_eq!(c.models, [PathBuf::from("m")]);
        assert!(c.strict);
        assert_eq!(c.limits.concurrency, 8);
        assert_eq!(c.limits.max_header_bytes, Limits::DEFAULT.max_header_bytes);
        assert!(ServerConfig::try_parse_from(["server", "--addr", "not-an-address"]).is_err());
    }
}
