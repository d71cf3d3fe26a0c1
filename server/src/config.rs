//! Command line and environment configuration.

use clap::Parser;
use std::net::SocketAddr;
use std::path::PathBuf;

/// Serves scenes and the built Scene Transformer app.
#[derive(Clone, Debug, Parser)]
#[command(name = "server", version, about)]
pub struct ServerConfig {
    /// Address to listen on.
    #[arg(long, env = "SCENE_TRANSFORMER_ADDR", default_value = "127.0.0.1:8080")]
    pub addr: SocketAddr,
    /// A directory of scene files (`.scene` binary or `.json`) to serve beside the embedded
    /// defaults. Repeatable.
    #[arg(long = "scenes", value_name = "DIR")]
    pub scenes: Vec<PathBuf>,
    /// The built app (Trunk's output directory).
    #[arg(long, env = "SCENE_TRANSFORMER_APP", value_name = "DIR", default_value = "dist")]
    pub app: PathBuf,
}
