//! The researcher's own dataset files: opened on the page, listed by the importer worker as it
//! reads them ([`crate::imports`]), a scenario picked opens like any scene. A share link to an
//! imported scene names its file (`file=`); opened without it, the page asks for that file and
//! restores the link once the file's listing reaches the scene.

use super::Analysis;
use crate::imports::{ImportClient, ImportedFile, pair_files};
use crate::share::ShareState;
use importer::protocol::Reply;
use leptos::prelude::*;
use std::sync::Arc;

/// Where the imports stand.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ImportState {
    pub files: Vec<ImportedFile>,
    /// The worker could not start or failed, or a pick failed: in the importer's words.
    pub error: Option<String>,
    /// A scenario asked for and not yet arrived: (file id, offset).
    pub picking: Option<(u32, u64)>,
}

/// A link that shows a scene of a file the page does not have yet.
#[derive(Clone, Debug, PartialEq)]
pub struct AwaitedLink {
    pub file: String,
    pub scene: String,
    pub link: ShareState,
}

impl Analysis {
    /// Opens dataset files (opened together: an INTERACTION CSV with its `.osm`, an AV2 scenario
    /// with its map archive): each is listed by the importer worker (started on first use).
    pub fn import_files(&self, files: Vec<web_sys::File>) {
        let a = *self;
        let names: Vec<String> = files.iter().map(|f| f.name()).collect();
        let (read, problems) = pair_files(&names);
        a.imports.update(|s| s.error = (!problems.is_empty()).then(|| problems.join("; ")));
        if read.is_empty() {
            return;
        }
        let Some(started) = a.import_client() else { return };
        for (main, companion) in read {
            let file = &files[main];
            let id = a.imports.with_untracked(|s| s.files.iter().map(|f| f.id + 1).max().unwrap_or(0));
            a.imports.update(|s| {
                s.files.push(ImportedFile {
                    id,
                    name: names[main].clone(),
                    entries: Vec::new(),
                    problems: Vec::new(),
                    finished: None,
                })
            });
            let sent = started.with_value(|c| c.as_ref().map(|c| c.list(id, file, companion.map(|i| &files[i]))));
            if let Some(Err(e)) = sent {
                a.imports.update(|s| s.error = Some(e));
            }
        }
    }

    /// The importer worker, started now if it was not.
    fn import_client(&self) -> Option<StoredValue<Option<ImportClient>, LocalStorage>> {
        let a = *self;
        if a.importer.with_value(|c| c.is_none()) {
            match ImportClient::start(
                move |reply| a.on_import_reply(reply),
                move |e| a.imports.update(|s| s.error = Some(e)),
            ) {
                Ok(client) => a.importer.set_value(Some(client)),
                Err(e) => {
                    a.imports.update(|s| s.error = Some(e));
                    return None;
                }
            }
        }
        Some(a.importer)
    }

    /// Imports scenario `offset` of file `file` and opens it.
    pub fn pick_imported(&self, file: u32, offset: u64) {
        let a = *self;
        a.imports.update(|s| {
            s.picking = Some((file, offset));
            s.error = None;
        });
        let sent = a.importer.with_value(|c| c.as_ref().map(|c| c.pick(file, offset)));
        if let Some(Err(e)) = sent {
            a.imports.update(|s| s.error = Some(e));
        }
    }

    fn on_import_reply(&self, reply: Reply) {
        let a = *self;
        match reply {
            Reply::Ready => {}
            Reply::Listed { file, entries } => {
                // A link waiting for this file's scene: pick it as soon as it is listed.
                let awaited = a.awaited_link.with_value(|w| w.as_ref().map(|w| w.scene.clone()));
                let found = awaited.and_then(|scene| entries.iter().find(|e| e.scene_id == scene).map(|e| e.offset));
                a.imports.update(|s| {
                    if let Some(f) = s.files.iter_mut().find(|f| f.id == file) {
                        f.entries.extend(entries);
                    }
                });
                if let Some(offset) = found {
                    a.pick_imported(file, offset);
                }
            }
            Reply::Problem { file, message } => a.imports.update(|s| {
                if let Some(f) = s.files.iter_mut().find(|f| f.id == file) {
                    f.problems.push(message);
                }
            }),
            Reply::Finished { file, bytes, fatal } => a.imports.update(|s| {
                if let Some(f) = s.files.iter_mut().find(|f| f.id == file) {
                    f.finished = Some(match fatal {
                        None => Ok(bytes),
                        Some(why) => Err(why),
                    });
                }
            }),
            Reply::Scene { file, offset, bytes } => {
                let name = a.imports.with_untracked(|s| s.files.iter().find(|f| f.id == file).map(|f| f.name.clone()));
                let name = name.unwrap_or_default();
                a.imports.update(|s| s.picking = s.picking.filter(|p| *p != (file, offset)));
                match scene::Scene::from_bytes(&bytes) {
                    Ok(scene) => {
                        let awaited = a.awaited_link.with_value(|w| w.as_ref().is_some_and(|w| w.scene == scene.id));
                        let link = if awaited {
                            a.awaiting_file.set(None);
                            a.awaited_link.try_update_value(|w| w.take()).flatten().map(|w| w.link)
                        } else {
                            None
                        };
                        a.stored.set(None);
                        a.selected_scene.set(Some(scene.id.clone()));
                        a.scene_file.set(Some(name));
                        a.open_scene(Arc::new(scene), link);
                    }
                    Err(e) => {
                        a.imports.update(|s| s.error = Some(format!("{name}: the imported scene does not decode: {e}")))
                    }
                }
            }
            Reply::PickFailed { file: _, offset: _, message } => a.imports.update(|s| {
                s.picking = None;
                s.error = Some(message);
            }),
        }
    }

    /// A link to a scene of a file: wait for the user to open that file (the page asks).
    /// A scene already listed in an opened file is picked at once.
    pub(super) fn await_file(&self, file: String, scene: String, link: ShareState) {
        let listed = self.imports.with_untracked(|s| {
            s.files.iter().find_map(|f| f.entries.iter().find(|e| e.scene_id == scene).map(|e| (f.id, e.offset)))
        });
        self.awaiting_file.set(Some((file.clone(), scene.clone())));
        self.awaited_link.set_value(Some(AwaitedLink { file, scene, link }));
        if let Some((file, offset)) = listed {
            self.pick_imported(file, offset);
        }
    }
}
