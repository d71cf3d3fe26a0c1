//! The importer worker's binary: Trunk builds it as a worker of its own (`data-type="worker"` in
//! `app/index.html`), which the page starts only when a dataset file is opened.

fn main() {
    importer::worker::serve();
}
