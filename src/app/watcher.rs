//! Watching the files a scene is built from. Each file's folder is watched, not the file, so
//! that editors which save by writing a new file and renaming it over the old one are seen
//! (the old file's watch would die with it). Events are debounced: an editor's several
//! writes of one save arrive as one change. A file counts as changed only when its stamp
//! (size, modification time, inode) differs from the last one seen: the operating system also
//! reports files being opened and read, by sylva's own reload among others.

use notify_debouncer_mini::notify::{RecommendedWatcher, RecursiveMode};
use notify_debouncer_mini::{new_debouncer, DebounceEventResult, Debouncer};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

/// How long a file must be quiet before its change is reported.
pub const DEBOUNCE: Duration = Duration::from_millis(100);

/// How long a changed file must keep its stamp before it is reported.
const SETTLE: Duration = Duration::from_millis(30);

/// Why the watcher could not start or watch a folder.
#[derive(Debug, thiserror::Error)]
#[error("cannot watch {path}: {message}", path = .path.display())]
pub struct WatchError {
    /// The folder.
    pub path: PathBuf,
    /// What the operating system said.
    pub message: String,
}

/// Watches a set of files, and whole folders, for changes.
pub struct FileWatcher {
    debouncer: Debouncer<RecommendedWatcher>,
    events: Receiver<DebounceEventResult>,
    /// Absolute paths of the watched files.
    files: BTreeSet<PathBuf>,
    /// Folders any file of which counts.
    whole_dirs: BTreeSet<PathBuf>,
    /// Folders watched now.
    watched: BTreeSet<PathBuf>,
    /// The last stamp seen of every file reported or watched.
    stamps: std::cell::RefCell<BTreeMap<PathBuf, Option<Stamp>>>,
}

/// What tells one version of a file from the next without reading it.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Stamp {
    len: u64,
    modified: Option<std::time::SystemTime>,
    /// A file replaced by a rename is a new inode, whatever its size and time.
    inode: u64,
}

fn stamp(path: &Path) -> Option<Stamp> {
    let m = std::fs::metadata(path).ok()?;
    #[cfg(unix)]
    let inode = std::os::unix::fs::MetadataExt::ino(&m);
    #[cfg(not(unix))]
    let inode = 0;
    Some(Stamp { len: m.len(), modified: m.modified().ok(), inode })
}

fn absolute(p: &Path) -> PathBuf {
    std::path::absolute(p).unwrap_or_else(|_| p.to_owned())
}

impl FileWatcher {
    /// A watcher that watches nothing yet.
    pub fn new() -> Result<Self, WatchError> {
        let (tx, events) = std::sync::mpsc::channel();
        let debouncer = new_debouncer(DEBOUNCE, tx).map_err(|e| WatchError { path: PathBuf::from("."), message: e.to_string() })?;
        Ok(FileWatcher {
            debouncer,
            events,
            files: BTreeSet::new(),
            whole_dirs: BTreeSet::new(),
            watched: BTreeSet::new(),
            stamps: Default::default(),
        })
    }

    /// Watches exactly `files` (and the folders given to [`FileWatcher::watch_dir`]), dropping
    /// files watched before that are not among them.
    pub fn watch_files(&mut self, files: &[PathBuf]) -> Result<(), WatchError> {
        self.files = files.iter().map(|f| absolute(f)).collect();
        let mut stamps = self.stamps.borrow_mut();
        for f in &self.files {
            stamps.entry(f.clone()).or_insert_with(|| stamp(f));
        }
        drop(stamps);
        self.sync()
    }

    /// Watches every file in `dir` (not its subfolders).
    pub fn watch_dir(&mut self, dir: &Path) -> Result<(), WatchError> {
        let dir = absolute(dir);
        if let Ok(entries) = std::fs::read_dir(&dir) {
            let mut stamps = self.stamps.borrow_mut();
            for e in entries.flatten() {
                stamps.entry(e.path()).or_insert_with(|| stamp(&e.path()));
            }
        }
        self.whole_dirs.insert(dir);
        self.sync()
    }

    fn sync(&mut self) -> Result<(), WatchError> {
        let wanted: BTreeSet<PathBuf> = self
            .files
            .iter()
            .filter_map(|f| f.parent().map(Path::to_owned))
            .chain(self.whole_dirs.iter().cloned())
            .collect();
        for dir in self.watched.difference(&wanted).cloned().collect::<Vec<_>>() {
            let _ = self.debouncer.watcher().unwatch(&dir);
            self.watched.remove(&dir);
        }
        for dir in wanted.difference(&self.watched).cloned().collect::<Vec<_>>() {
            self.debouncer
                .watcher()
                .watch(&dir, RecursiveMode::NonRecursive)
                .map_err(|e| WatchError { path: dir.clone(), message: e.to_string() })?;
            self.watched.insert(dir);
        }
        Ok(())
    }

    /// Whether `path` is one the caller asked to watch and it differs from when last seen
    /// (then the new stamp is kept).
    fn changed(&self, path: &Path) -> bool {
        let wanted = self.files.contains(path) || path.parent().is_some_and(|d| self.whole_dirs.contains(d));
        if !wanted {
            return false;
        }
        let now = stamp(path);
        let mut stamps = self.stamps.borrow_mut();
        let before = stamps.insert(path.to_owned(), now.clone());
        before != Some(now)
    }

    /// Waits up to `timeout` for changes; returns the changed watched files (absolute, each
    /// once), empty when none changed in time. Changes arriving together are returned
    /// together.
    pub fn wait(&self, timeout: Duration) -> Vec<PathBuf> {
        let deadline = Instant::now() + timeout;
        let mut changed = BTreeSet::new();
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let batch = if changed.is_empty() { self.events.recv_timeout(left) } else { self.events.try_recv().map_err(|_| RecvTimeoutError::Timeout) };
            match batch {
                Ok(Ok(events)) => changed.extend(events.into_iter().map(|e| e.path).filter(|p| self.changed(p))),
                Ok(Err(e)) => tracing::warn!("file watcher: {e}"),
                Err(_) => break,
            }
        }
        // A save may still be under way (the event that woke us can be a read just before
        // it): report the files once they have kept one stamp for a little while.
        if !changed.is_empty() {
            for _ in 0..20 {
                std::thread::sleep(SETTLE);
                let mut stamps = self.stamps.borrow_mut();
                let mut settled = true;
                for path in &changed {
                    let now = stamp(path);
                    if stamps.get(path) != Some(&now) {
                        stamps.insert(path.clone(), now);
                        settled = false;
                    }
                }
                if settled {
                    break;
                }
            }
        }
        changed.into_iter().collect()
    }

    /// The changes that arrived since the last call, without waiting.
    pub fn poll(&self) -> Vec<PathBuf> {
        self.wait(Duration::ZERO)
    }
}

/// Milliseconds since the newest modification of `files` (the save a reload answers), or
/// `None` if none can be read.
pub fn since_modified_ms(files: &[PathBuf]) -> Option<f64> {
    let newest = files.iter().filter_map(|f| std::fs::metadata(f).and_then(|m| m.modified()).ok()).max()?;
    std::time::SystemTime::now().duration_since(newest).ok().map(|d| d.as_secs_f64() * 1e3)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("sylva-watch-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn wait_for(w: &FileWatcher, file: &Path) -> bool {
        let deadline = Instant::now() + Duration::from_secs(5);
        while Instant::now() < deadline {
            if w.wait(Duration::from_millis(500)).iter().any(|p| p == file) {
                return true;
            }
        }
        false
    }

    #[test]
    fn a_write_and_a_rename_over_the_file_are_both_seen_and_others_are_not() {
        let dir = scratch("rename");
        let file = dir.join("scene.ron");
        std::fs::write(&file, "a").unwrap();
        let mut w = FileWatcher::new().unwrap();
        w.watch_files(std::slice::from_ref(&file)).unwrap();
        // Another length: the stamp must differ even within the file system's clock tick.
        std::fs::write(&file, "bb").unwrap();
        assert!(wait_for(&w, &absolute(&file)), "a plain write is seen");
        // Save by rename-and-replace, as many editors do.
        let tmp = dir.join(".scene.ron.swp");
        std::fs::write(&tmp, "ccc").unwrap();
        std::fs::rename(&tmp, &file).unwrap();
        assert!(wait_for(&w, &absolute(&file)), "a rename over the file is seen");
        // A second rename-and-replace: the watch survives the first.
        std::fs::write(&tmp, "dddd").unwrap();
        std::fs::rename(&tmp, &file).unwrap();
        assert!(wait_for(&w, &absolute(&file)), "the watch survives a replace");
        std::fs::write(dir.join("other.txt"), "x").unwrap();
        let _ = std::fs::read_to_string(&file).unwrap();
        assert!(w.wait(Duration::from_millis(400)).is_empty(), "unwatched files and reads are ignored");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
