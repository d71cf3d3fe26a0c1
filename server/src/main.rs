use clap::Parser;
use server::{LogFormat, ServerConfig};
use std::io::IsTerminal;
use tracing_subscriber::EnvFilter;

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    let config = ServerConfig::parse();
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    // Logs go to stderr; stdout carries only the line saying where the server runs.
    let logs = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr);
    match config.log_format {
        LogFormat::Text => logs.with_ansi(std::io::stderr().is_terminal()).init(),
        LogFormat::Json => logs.json().init(),
    }
    let state = server::load(&config)?;
    let rejected = state.rejected();
    if !rejected.is_empty() {
        eprintln!("Rejected at start-up ({}), serving the rest:", rejected.len());
        for r in &rejected {
            eprintln!("  {}: {}", r.path, r.reason);
        }
    }
    let listener = tokio::net::TcpListener::bind(config.addr)
        .await
        .map_err(|e| anyhow::anyhow!("cannot listen on {}: {e}", config.addr))?;
    let addr = listener.local_addr()?;
    tracing::info!("serving on http://{addr}/");
    println!(
        "Scene Transformer is running at http://{addr}/ ({} scenes, {} models)",
        state.scenes.len(),
        state.models.len()
    );
    server::serve(&config, state, listener).await?;
    Ok(())
}
