//! Browser entry point: installs the panic hook and mounts the app. Everything else lives in the
//! library so that browser tests can mount it.

fn main() {
    app::run_constructors_once();
    console_error_panic_hook::set_once();
    leptos::mount::mount_to_body(app::App);
}
