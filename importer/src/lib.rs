//! The importers in the browser, off the page's thread and out of the page's module (so that a
//! first visit never downloads them): the page posts dataset files (`File`s) to this worker,
//! which lists their scenarios record by record as it reads ([`protocol::Reply::Listed`]) and
//! imports the one picked ([`protocol::Reply::Scene`]: the scene in `scene::codec`'s binary
//! format, which the page opens as it opens a `.scene` file).
//!
//! Files are read through [`blob::BlobReader`]: `FileReaderSync` on one slice at a time, so a
//! shard of hundreds of MB is never in memory whole.
//!
//! Formats: WOMD `Scenario` TFRecord files (`*.tfrecord*`), listed record by record
//! (`data::import::womd_scenario::{listing, scene_at_offset}`); INTERACTION track CSVs with their
//! lanelet2 map and Argoverse 2 scenario parquet files with their map archive, read whole (their
//! files are tens of MB at most) through `data::import::{interaction, av2}::import_from`.

pub mod blob;
pub mod protocol;
pub mod worker;
