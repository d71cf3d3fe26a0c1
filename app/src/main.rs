//! Browser entry point, for the page and for its inference worker alike: the worker runs this
//! same module (`app/inference_worker.js`), so `main` serves forward passes there and mounts the
//! app on the page. Everything else lives in the library so that browser tests can mount it.

fn main() {
    app::run_constructors_once();
    if app::worker::in_worker() {
        app::worker::serve();
        return;
    }
    console_error_panic_hook::set_once();
    leptos::mount::mount_to_body(app::App);
}
