//! The messages between the page and the importer worker: postcard bytes in a `Uint8Array`
//! (the `msg` field of the posted object; a [`Request::List`] also carries the `File` itself in
//! its `file` field, since a `File` is not plain data).

use serde::{Deserialize, Serialize};

/// A message to the worker.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Request {
    /// List the scenarios of the `File` posted with this message; the page numbers its files.
    List { file: u32 },
    /// Import the scenario whose record starts at byte `offset` of file `file` (listed before).
    Pick { file: u32, offset: u64 },
}

/// One scenario of a file, as listed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Entry {
    /// What [`Request::Pick`] names: the byte offset of its record (TFRecord), or its index
    /// among the file's scenes (formats read whole).
    pub offset: u64,
    /// The id in the file (WOMD `scenario_id`, AV2 scenario id, INTERACTION window).
    pub scenario_id: String,
    /// The id of the scene it imports as.
    pub scene_id: String,
    /// Where it is, in words ("WOMD scenario at byte 0").
    pub label: String,
}

/// A message from the worker.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Reply {
    /// The worker runs and reads messages.
    Ready,
    /// More scenarios of `file`, in file order (sent in batches while it is read).
    Listed { file: u32, entries: Vec<Entry> },
    /// A record of `file` that could not be listed, in the importer's words (file, byte offset,
    /// what is wrong); the listing goes on.
    Problem { file: u32, message: String },
    /// The listing of `file` ended: after `bytes` bytes, with `fatal` the reason when the rest of
    /// the file could not be read.
    Finished { file: u32, bytes: u64, fatal: Option<String> },
    /// The scene picked, encoded (`Scene::to_binary`).
    Scene { file: u32, offset: u64, bytes: Vec<u8> },
    /// The scenario picked could not be imported, in the importer's words.
    PickFailed { file: u32, offset: u64, message: String },
}

/// What a file is, by its name.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FileKind {
    /// WOMD `Scenario` TFRecord (`*.tfrecord*`): listed record by record.
    Womd,
    /// INTERACTION track CSV (`*.csv`), read with its lanelet2 map.
    Interaction,
    /// Argoverse 2 scenario parquet (`scenario_<id>.parquet`), read with its map archive.
    Av2,
    /// A lanelet2 map (`*.osm`): an INTERACTION recording's companion.
    Lanelet2Map,
    /// An AV2 map archive (`log_map_archive_<id>.json`): an AV2 scenario's companion.
    Av2Map,
}

/// How a file's name says what it is, or why the page cannot read it.
pub fn kind_of(name: &str) -> Result<FileKind, String> {
    if name.contains(".tfrecord") {
        Ok(FileKind::Womd)
    } else if name.ends_with(".csv") {
        Ok(FileKind::Interaction)
    } else if name.starts_with("scenario_") && name.ends_with(".parquet") {
        Ok(FileKind::Av2)
    } else if name.ends_with(".osm") {
        Ok(FileKind::Lanelet2Map)
    } else if name.starts_with("log_map_archive_") && name.ends_with(".json") {
        Ok(FileKind::Av2Map)
    } else {
        Err(format!(
            "{name}: not a file the page can import (WOMD Scenario TFRecords *.tfrecord*; INTERACTION \
             track CSVs with their lanelet2 map *.osm; Argoverse 2 scenario_<id>.parquet with its \
             log_map_archive_<id>.json)"
        ))
    }
}

/// Which of the files opened together are read, each with the companion it needs (by index):
/// an INTERACTION CSV takes the one `.osm` opened with it, an AV2 scenario the map archive of its
/// id (or the only one). Maps are companions, never read alone. The problems name each file
/// that cannot be read and why; the others are still read.
pub fn pair_files(names: &[String]) -> (Vec<(usize, Option<usize>)>, Vec<String>) {
    let kinds: Vec<Result<FileKind, String>> = names.iter().map(|n| kind_of(n)).collect();
    let of = |k: FileKind| -> Vec<usize> { (0..names.len()).filter(|&i| kinds[i] == Ok(k)).collect() };
    let (osm, av2_maps) = (of(FileKind::Lanelet2Map), of(FileKind::Av2Map));
    let mut read = Vec::new();
    let mut problems: Vec<String> = kinds.iter().filter_map(|k| k.clone().err()).collect();
    for (i, kind) in kinds.iter().enumerate() {
        match kind {
            Ok(FileKind::Womd) => read.push((i, None)),
            Ok(FileKind::Interaction) => match osm.as_slice() {
                [map] => read.push((i, Some(*map))),
                [] => problems.push(format!(
                    "{}: an INTERACTION recording needs its lanelet2 map: open the .osm with it",
                    names[i]
                )),
                _ => problems.push(format!(
                    "{}: several lanelet2 maps were opened with it; open one recording's CSV files with its one map",
                    names[i]
                )),
            },
            Ok(FileKind::Av2) => {
                let id = names[i].trim_start_matches("scenario_").trim_end_matches(".parquet");
                let exact = av2_maps.iter().copied().find(|&m| names[m] == format!("log_map_archive_{id}.json"));
                match (exact, av2_maps.as_slice()) {
                    (Some(m), _) | (None, &[m]) => read.push((i, Some(m))),
                    (None, []) => problems.push(format!(
                        "{}: an Argoverse 2 scenario needs its map: open log_map_archive_{id}.json with it",
                        names[i]
                    )),
                    (None, _) => problems
                        .push(format!("{}: none of the map archives opened is log_map_archive_{id}.json", names[i])),
                }
            }
            Ok(FileKind::Lanelet2Map) | Ok(FileKind::Av2Map) | Err(_) => {}
        }
    }
    if read.is_empty() && problems.is_empty() {
        problems.push("only maps were opened: open the recordings or scenarios with them".into());
    }
    (read, problems)
}

pub fn encode<T: Serialize>(value: &T) -> Vec<u8> {
    postcard::to_allocvec(value).expect("postcard encodes plain data")
}

pub fn decode<T: for<'de> Deserialize<'de>>(bytes: &[u8]) -> Result<T, String> {
    postcard::from_bytes(bytes).map_err(|e| format!("undecodable importer message: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn files_opened_together_pair_with_the_maps_they_need() {
        let (read, problems) =
            pair_files(&names(&["a.tfrecord-00000-of-00001", "vehicle_tracks_000.csv", "DR_USA.osm"]));
        assert_eq!(read, [(0, None), (1, Some(2))]);
        assert!(problems.is_empty(), "{problems:?}");
        let (read, problems) = pair_files(&names(&[
            "scenario_b.parquet",
            "log_map_archive_a.json",
            "log_map_archive_b.json",
            "scenario_c.parquet",
        ]));
        assert_eq!(read, [(0, Some(2))]);
        assert_eq!(problems.len(), 1);
        assert!(
            problems[0].contains("scenario_c.parquet") && problems[0].contains("log_map_archive_c.json"),
            "{problems:?}"
        );
        let (read, problems) = pair_files(&names(&["tracks.csv", "notes.txt"]));
        assert!(read.is_empty());
        assert!(
            problems.iter().any(|p| p.contains("notes.txt") && p.contains("not a file the page can import")),
            "{problems:?}"
        );
        assert!(problems.iter().any(|p| p.contains("tracks.csv") && p.contains(".osm")), "{problems:?}");
        let (read, problems) = pair_files(&names(&["a.osm"]));
        assert!(read.is_empty() && problems[0].contains("only maps"), "{problems:?}");
    }
}
