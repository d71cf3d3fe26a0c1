//! The inference worker's binary: Trunk builds it beside the app (`index.html`,
//! `data-type="worker"`); everything it does is [`app::worker::serve`].

fn main() {
    app::run_constructors_once();
    app::worker::serve();
}
