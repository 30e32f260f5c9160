//! The peers' presets in the studio: importing 3D Slicer's presets.xml or .vp and ParaView's
//! colour-map JSON (dropped on the window, or File ▸ Import), each preset converted for the current
//! volume and saved into the browser's "Imported" group; exporting the current preset for Slicer
//! or ParaView.

use super::StudioApp;
use crate::preset::peer::{self, Target};
use std::path::Path;

pub use crate::preset::peer::ExportFormat;

impl StudioApp {
    /// The current volume as the peers' conversions need it.
    pub fn peer_target(&self) -> Target {
        Target::of(&self.volume, &self.volume_spec)
    }

    /// Imports a peer preset file: every preset in it is converted for the current volume and
    /// saved (atomically) into the browser's "Imported" group; a file of one preset also loads it
    /// (one undo step). The status line says what converted how.
    pub fn import_peer(&mut self, path: &Path) {
        let target = self.peer_target();
        let imported = match peer::import_file(path, &self.preset, Some(&target)) {
            Ok(i) => i,
            Err(e) => {
                self.error = Some(e.to_string());
                return;
            }
        };
        let Some(dir) = self.browser.imported_dir() else {
            self.error = Some("imported presets need a folder beside the studio's state file; none is set".into());
            return;
        };
        if let Err(e) = std::fs::create_dir_all(&dir) {
            self.error = Some(format!("{}: {e}", dir.display()));
            return;
        }
        let mut saved = 0;
        for p in &imported.presets {
            if let Err(e) = p.validate() {
                self.error = Some(format!(
                    "{}: {}: field `{}`: {}",
                    path.display(),
                    p.name,
                    e.field,
                    e.message
                ));
                continue;
            }
            let file = dir.join(format!("{}.json", peer::file_stem(&p.name)));
            match p.save(&file) {
                Ok(()) => saved += 1,
                Err(e) => self.error = Some(e.to_string()),
            }
        }
        if let [one] = imported.presets.as_slice() {
            self.replace_preset(one.clone());
            self.follow_loaded();
        }
        self.browser.open = true;
        self.browser.rescan();
        let mut status = format!(
            "imported {saved} preset{} from {} into {}",
            if saved == 1 { "" } else { "s" },
            path.display(),
            dir.display()
        );
        if !imported.notes.is_empty() {
            status.push_str(&format!(
                " ({} notes: {})",
                imported.notes.len(),
                imported.notes.join("; ")
            ));
        }
        self.status = status;
    }

    /// Writes the current preset in a peer's format (atomically).
    pub fn export_peer(&mut self, format: ExportFormat, path: &Path) {
        let target = self.peer_target();
        let text = peer::export(format, &self.preset, Some(&target));
        match text {
            Err(e) => self.error = Some(e),
            Ok((text, notes)) => match crate::atomic_write::write_atomic(path, |w| w.write_all(text.as_bytes())) {
                Ok(()) => {
                    self.error = None;
                    self.status = format!(
                        "exported {}{}",
                        path.display(),
                        if notes.is_empty() {
                            String::new()
                        } else {
                            format!(" ({})", notes.join("; "))
                        }
                    );
                }
                Err(e) => self.error = Some(format!("{}: {e}", path.display())),
            },
        }
    }
}
