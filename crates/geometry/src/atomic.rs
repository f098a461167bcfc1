//! Atomic file output: write to a temporary name in the same folder, then rename.
//!
//! Temporaries in flight are registered ([`pending_remove`], [`pending_restore`]), so an
//! interrupt handler can call [`clean_up_pending`] and leave no partial output behind.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

/// What an interrupted process must undo.
#[derive(Debug)]
enum Pending {
    /// A temporary file or folder to delete.
    Remove(PathBuf),
    /// A folder moved aside to be put back where the new one did not arrive.
    Restore { from: PathBuf, to: PathBuf },
}

static PENDING: Mutex<Vec<(u64, Pending)>> = Mutex::new(Vec::new());
/// Outputs this process has renamed into place, whole.
static COMMITTED: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// Records that `path` (a file or folder) is in place and whole, so that an
/// interrupt that comes after it can say so ([`committed`]).
pub fn note_committed(path: &Path) {
    if let Ok(mut c) = COMMITTED.lock() {
        c.push(path.to_path_buf());
    }
}

/// The outputs recorded by [`note_committed`] (and [`write_atomic`]), in order.
pub fn committed() -> Vec<PathBuf> {
    COMMITTED.lock().map(|c| c.clone()).unwrap_or_default()
}
static NEXT: AtomicU64 = AtomicU64::new(0);

/// Keeps an entry registered while alive; dropping it unregisters the entry.
#[derive(Debug)]
pub struct PendingGuard(u64);

impl Drop for PendingGuard {
    fn drop(&mut self) {
        if let Ok(mut p) = PENDING.lock() {
            p.retain(|(id, _)| *id != self.0);
        }
    }
}

fn register(entry: Pending) -> PendingGuard {
    let id = NEXT.fetch_add(1, Ordering::Relaxed);
    if let Ok(mut p) = PENDING.lock() {
        p.push((id, entry));
    }
    PendingGuard(id)
}

/// Registers a temporary file or folder that an interrupt must delete.
pub fn pending_remove(path: &Path) -> PendingGuard {
    register(Pending::Remove(path.to_path_buf()))
}

/// Registers a folder moved aside (`from`) that an interrupt must move back to `to`
/// when `to` is missing.
pub fn pending_restore(from: &Path, to: &Path) -> PendingGuard {
    register(Pending::Restore { from: from.to_path_buf(), to: to.to_path_buf() })
}

/// Undoes every registered temporary (newest first) and returns how many there were.
/// For interrupt handlers: afterwards the process should exit.
pub fn clean_up_pending() -> usize {
    let Ok(mut p) = PENDING.lock() else { return 0 };
    let n = p.len();
    while let Some((_, entry)) = p.pop() {
        match entry {
            Pending::Remove(path) => {
                if path.is_dir() {
                    let _ = std::fs::remove_dir_all(&path);
                } else {
                    let _ = std::fs::remove_file(&path);
                }
            }
            Pending::Restore { from, to } => {
                if !to.exists() && from.exists() {
                    let _ = std::fs::rename(&from, &to);
                } else if from.exists() {
                    let _ = std::fs::remove_dir_all(&from);
                }
            }
        }
    }
    n
}

/// The temporary sibling of `path` that [`write_atomic`] writes first.
pub fn temporary_path(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "output".into());
    path.with_file_name(format!(".{name}.{}.tmp", std::process::id()))
}

/// Writes `bytes` to `path` so that readers see either the old file or the whole new one.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = temporary_path(path);
    let _pending = pending_remove(&tmp);
    let result = (|| {
        let mut file = std::fs::File::create(&tmp)?;
        file.write_all(bytes)?;
        file.sync_all()?;
        std::fs::rename(&tmp, path)?;
        note_committed(path);
        Ok(())
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_whole_file_and_leaves_no_temporary() {
        let dir = std::env::temp_dir().join(format!("bodyshape-atomic-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let path = dir.join("a.txt");
        write_atomic(&path, b"hello").expect("write");
        assert_eq!(std::fs::read(&path).expect("read"), b"hello");
        assert!(!temporary_path(&path).exists());
        // A folder that does not exist fails and leaves nothing behind.
        assert!(write_atomic(&dir.join("missing/b.txt"), b"x").is_err());
        std::fs::remove_dir_all(&dir).expect("cleanup");
        // One test: the registry is process-wide, and a parallel test's clean-up would
        // take the other's temporaries too.
        clean_up_removes_what_is_pending_and_restores_what_was_moved();
    }

    fn clean_up_removes_what_is_pending_and_restores_what_was_moved() {
        let dir = std::env::temp_dir().join(format!("bodyshape-pending-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("old")).expect("dir");
        std::fs::write(dir.join("t.tmp"), b"x").expect("write");
        let _a = pending_remove(&dir.join("t.tmp"));
        let _b = pending_restore(&dir.join("old"), &dir.join("out"));
        {
            let _c = pending_remove(&dir.join("dropped"));
        }
        assert_eq!(clean_up_pending(), 2);
        assert!(!dir.join("t.tmp").exists() && dir.join("out").is_dir() && !dir.join("old").exists());
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }
}
