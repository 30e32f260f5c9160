//! What the studio remembers between runs: the last volume and preset, the window size, and the
//! recent volumes and presets. One JSON file, written atomically: `$VOLSTUDIO_STATE`, else
//! `$XDG_CONFIG_HOME/volstudio/state.json`, else `~/.config/volstudio/state.json`. A missing or
//! unreadable file is a fresh start, never an error that stops the studio.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Entries kept in each recent list.
pub const RECENT: usize = 10;

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Memory {
    /// The volume open at the end of the last session.
    pub volume: Option<String>,
    /// The preset in use then (its JSON, so that a preset never saved to a file is not lost).
    pub preset: Option<serde_json::Value>,
    /// The window's inner size in points.
    pub window: Option<[f32; 2]>,
    /// Most recent first.
    pub recent_volumes: Vec<String>,
    pub recent_presets: Vec<String>,
    /// The panels' sizes in points, as the user left them: the left panel's width and the
    /// bottom panel's height.
    pub panels: Option<[f32; 2]>,
    /// What the view draws over the image.
    pub overlay: Overlay,
}

/// What the view draws over the rendered image (the View menu).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Overlay {
    /// The volume's bounding box.
    pub bounding_box: bool,
    /// Three axes at the box's corner, labelled R, A, S.
    pub axes: bool,
}

impl Default for Overlay {
    fn default() -> Self {
        Overlay {
            bounding_box: false,
            axes: true,
        }
    }
}

impl Memory {
    /// Where the memory lives on this machine, if anywhere.
    pub fn default_path() -> Option<PathBuf> {
        if let Some(p) = std::env::var_os("VOLSTUDIO_STATE") {
            return Some(PathBuf::from(p));
        }
        let base = std::env::var_os("XDG_CONFIG_HOME")
            .map(PathBuf::from)
            .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".config")))?;
        Some(base.join("volstudio").join("state.json"))
    }

    /// Reads the memory; a missing or broken file gives a fresh one (and says why, for the
    /// status line, when it was broken).
    pub fn load(path: &Path) -> (Memory, Option<String>) {
        match std::fs::read_to_string(path) {
            Err(_) => (Memory::default(), None),
            Ok(text) => match serde_json::from_str(&text) {
                Ok(m) => (m, None),
                Err(e) => (
                    Memory::default(),
                    Some(format!("{}: not read ({e}); starting fresh", path.display())),
                ),
            },
        }
    }

    /// Writes the memory atomically ([`crate::atomic_write`]).
    pub fn save(&self, path: &Path) -> std::io::Result<()> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir)?;
        }
        let text = serde_json::to_string_pretty(self).map_err(std::io::Error::other)?;
        crate::atomic_write::write_atomic(path, |w| w.write_all(text.as_bytes()))
    }

    /// Puts `entry` first in `list`, once, keeping at most [`RECENT`].
    pub fn remember(list: &mut Vec<String>, entry: &str) {
        list.retain(|e| e != entry);
        list.insert(0, entry.to_string());
        list.truncate(RECENT);
    }
}
