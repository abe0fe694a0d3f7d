//! The one way beltsim writes a file that others read, possibly while it runs and possibly on
//! a shared file system: to a temporary file in the target's folder, flushed to the disk, then
//! renamed over the target, and the folder flushed after the rename. A killed process, or a
//! machine that loses power, leaves the whole new file or the whole previous one, never half of
//! either.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

/// Write `bytes` to `path` atomically (see [`write_atomic_with`]).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomic_with(path, |w| {
        w.write_all(bytes)?;
        Ok(())
    })
}

/// Write the file `path` by `fill` atomically: `fill` writes into a temporary file created in
/// `path`'s folder (a unique name, removed if anything fails; the permissions of a new file,
/// 0666 less the umask); the file is flushed and synced
/// to the disk (`fsync`), renamed over `path`, and the folder is synced so that the rename
/// itself is durable.
pub fn write_atomic_with(
    path: &Path,
    fill: impl FnOnce(&mut dyn Write) -> Result<()>,
) -> Result<()> {
    let mut batch = Batch::default();
    batch.stage_with(path, fill)?;
    batch.commit()
}

/// Files replaced together, each atomically as by [`write_atomic`], with one sync of their
/// folder: [`Batch::stage`] writes a file's temporary, [`Batch::commit`] syncs every staged
/// temporary to the disk at once (one thread each, so that the disk's waits overlap: on one
/// core, writing and syncing a run-one's five files took 2.1 ms so against 3.4 ms one after
/// another), then renames them over their targets, in the order staged, and syncs each folder
/// once (a folder's sync was a fifth of the writing of a run's five files). A batch dropped
/// without a commit, a stage that fails or a sync that fails removes the temporary files and
/// leaves every target as it was.
#[derive(Debug, Default)]
pub struct Batch {
    staged: Vec<(tempfile::NamedTempFile, PathBuf)>,
}

impl Batch {
    /// Stage `bytes` as the next content of `path`.
    pub fn stage(&mut self, path: &Path, bytes: &[u8]) -> Result<()> {
        self.stage_with(path, |w| {
            w.write_all(bytes)?;
            Ok(())
        })
    }

    /// Stage the content that `fill` writes as the next content of `path`.
    pub fn stage_with(
        &mut self,
        path: &Path,
        fill: impl FnOnce(&mut dyn Write) -> Result<()>,
    ) -> Result<()> {
        let dir = folder(path);
        let mut builder = tempfile::Builder::new();
        builder.prefix(".beltsim-").suffix(".tmp");
        // The permissions a plain file write gives (0666 less the umask), not the 0600 of a
        // temporary file: others read these files.
        #[cfg(unix)]
        builder.permissions(std::os::unix::fs::PermissionsExt::from_mode(0o666));
        let mut tmp = builder
            .tempfile_in(dir)
            .with_context(|| format!("cannot create a temporary file in {}", dir.display()))?;
        {
            let mut w = std::io::BufWriter::new(tmp.as_file_mut());
            fill(&mut w).with_context(|| format!("cannot write {}", path.display()))?;
            w.flush()
                .with_context(|| format!("cannot write {}", path.display()))?;
        }
        self.staged.push((tmp, path.to_path_buf()));
        Ok(())
    }

    /// Sync the staged files to the disk, rename them over their targets and sync their
    /// folders.
    pub fn commit(self) -> Result<()> {
        sync_all(&self.staged)?;
        rename_all(self.staged)
    }

    /// Commit the staged files, and only once their renames are on the disk replace `path` by
    /// `bytes` (atomically, as by [`write_atomic`]): a file whose presence says that the others
    /// are complete. Its temporary is written and synced with the others'; if anything fails
    /// before its rename, `path` is left as it was.
    pub fn commit_then(mut self, path: &Path, bytes: &[u8]) -> Result<()> {
        self.stage(path, bytes)?;
        sync_all(&self.staged)?;
        let last = self.staged.pop();
        rename_all(self.staged)?;
        rename_all(last.into_iter().collect())
    }
}

/// A staged temporary and the file it replaces.
type Staged = (tempfile::NamedTempFile, PathBuf);

/// Sync every staged temporary to the disk, each in a thread of its own but the first (in the
/// caller's); where a thread cannot be started, its file is synced in the caller's. The first
/// error, in the order staged.
fn sync_all(staged: &[Staged]) -> Result<()> {
    let sync = |tmp: &tempfile::NamedTempFile| {
        tmp.as_file()
            .sync_all()
            .with_context(|| format!("cannot sync {} to the disk", tmp.path().display()))
    };
    let Some(((first, _), rest)) = staged.split_first() else {
        return Ok(());
    };
    std::thread::scope(|s| {
        let threads: Vec<_> = rest
            .iter()
            .map(|(tmp, _)| {
                std::thread::Builder::new()
                    .name("beltsim-sync".into())
                    .spawn_scoped(s, move || sync(tmp))
                    .map_err(|_| tmp)
            })
            .collect();
        let mut result = sync(first);
        for t in threads {
            let r = match t {
                Ok(handle) => handle
                    .join()
                    .unwrap_or_else(|_| Err(anyhow::anyhow!("a thread syncing a file panicked"))),
                Err(tmp) => sync(tmp),
            };
            result = result.and(r);
        }
        result
    })
}

/// Rename the staged (and synced) temporaries over their targets, in order, and sync each of
/// their folders once.
fn rename_all(staged: Vec<Staged>) -> Result<()> {
    let mut folders: Vec<PathBuf> = Vec::new();
    for (tmp, path) in staged {
        tmp.persist(&path)
            .map_err(|e| e.error)
            .with_context(|| format!("cannot rename a temporary file to {}", path.display()))?;
        let dir = folder(&path);
        if !folders.iter().any(|f| f == dir) {
            folders.push(dir.to_path_buf());
        }
    }
    folders.iter().try_for_each(|d| sync_dir(d))
}

/// The folder of `path` (`.` for a bare file name).
fn folder(path: &Path) -> &Path {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    }
}

/// Sync a folder, so that a rename into it survives a power loss. On systems where a folder
/// cannot be opened as a file (Windows), the rename is as durable as the system makes it.
fn sync_dir(dir: &Path) -> Result<()> {
    #[cfg(unix)]
    {
        std::fs::File::open(dir)
            .and_then(|d| d.sync_all())
            .with_context(|| format!("cannot sync the folder {}", dir.display()))?;
    }
    #[cfg(not(unix))]
    let _ = dir;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("beltsim-atomic-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("dir");
        d
    }

    /// The target holds the new bytes and no temporary file is left beside it.
    #[test]
    fn replaces_the_target_and_leaves_nothing_else() {
        let d = scratch("replace");
        let p = d.join("a.csv");
        write_atomic(&p, b"old\n").expect("first");
        write_atomic(&p, b"new,contents\n").expect("second");
        assert_eq!(std::fs::read(&p).expect("read"), b"new,contents\n");
        let names: Vec<_> = std::fs::read_dir(&d)
            .expect("list")
            .map(|e| e.expect("entry").file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("a.csv")]);
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            // Others may read it: the permissions of a plain write, not those of a temporary file.
            let plain = d.join("plain");
            std::fs::write(&plain, b"x").expect("plain");
            let mode = |p: &Path| std::fs::metadata(p).expect("meta").permissions().mode() & 0o777;
            assert_eq!(mode(&p), mode(&plain));
        }
        let _ = std::fs::remove_dir_all(&d);
    }

    /// A writer that fails leaves the previous file whole and no temporary file.
    #[test]
    fn a_failed_write_keeps_the_previous_file() {
        let d = scratch("fail");
        let p = d.join("b.txt");
        write_atomic(&p, b"kept").expect("first");
        let e = write_atomic_with(&p, |w| {
            w.write_all(b"half")?;
            anyhow::bail!("disk full")
        })
        .expect_err("must fail");
        assert!(format!("{e:#}").contains("b.txt"), "{e:#}");
        assert_eq!(std::fs::read(&p).expect("read"), b"kept");
        assert_eq!(std::fs::read_dir(&d).expect("list").count(), 1);
        let _ = std::fs::remove_dir_all(&d);
    }

    /// A batch replaces all its targets at its commit and none before; one that fails at a
    /// stage, or is dropped, leaves every target whole and no temporary file.
    #[test]
    fn a_batch_replaces_all_its_files_at_the_commit_or_none() {
        let d = scratch("batch");
        let (a, b) = (d.join("a.csv"), d.join("b.csv"));
        write_atomic(&a, b"a0").expect("a0");
        write_atomic(&b, b"b0").expect("b0");
        let list = |d: &Path| {
            let mut names: Vec<_> = std::fs::read_dir(d)
                .expect("list")
                .map(|e| e.expect("entry").file_name().to_string_lossy().to_string())
                .collect();
            names.sort();
            names
        };
        // Staged, not committed: the targets keep their content until the commit.
        let mut batch = Batch::default();
        batch.stage(&a, b"a1").expect("stage a");
        batch.stage(&b, b"b1").expect("stage b");
        assert_eq!(std::fs::read(&a).expect("read"), b"a0");
        assert_eq!(list(&d).len(), 4, "{:?}", list(&d));
        batch.commit().expect("commit");
        assert_eq!(std::fs::read(&a).expect("read"), b"a1");
        assert_eq!(std::fs::read(&b).expect("read"), b"b1");
        assert_eq!(list(&d), ["a.csv", "b.csv"]);
        // A stage that fails: the batch is dropped, the first file's new content with it.
        let mut batch = Batch::default();
        batch.stage(&a, b"a2").expect("stage a");
        let e = batch
            .stage_with(&b, |w| {
                w.write_all(b"half")?;
                anyhow::bail!("disk full")
            })
            .expect_err("must fail");
        assert!(format!("{e:#}").contains("b.csv"), "{e:#}");
        drop(batch);
        assert_eq!(std::fs::read(&a).expect("read"), b"a1");
        assert_eq!(std::fs::read(&b).expect("read"), b"b1");
        assert_eq!(list(&d), ["a.csv", "b.csv"]);
        let _ = std::fs::remove_dir_all(&d);
    }

    /// `commit_then` replaces every staged file and then the marker; a marker that cannot be
    /// staged (its folder is missing) leaves every target as it was and no temporary file.
    #[test]
    fn commit_then_writes_the_marker_last_or_nothing() {
        let d = scratch("marker");
        let names = ["a.csv", "b.csv", "c.csv", "d.csv", "e.csv", "f.csv"];
        for n in names {
            write_atomic(&d.join(n), b"old").expect("old");
        }
        let mut batch = Batch::default();
        for n in names {
            batch.stage(&d.join(n), n.as_bytes()).expect("stage");
        }
        let e = batch
            .commit_then(&d.join("missing").join("result.json"), b"{}")
            .expect_err("no such folder");
        assert!(format!("{e:#}").contains("missing"), "{e:#}");
        for n in names {
            assert_eq!(std::fs::read(d.join(n)).expect("read"), b"old");
        }
        assert_eq!(std::fs::read_dir(&d).expect("list").count(), names.len());
        let mut batch = Batch::default();
        for n in names {
            batch.stage(&d.join(n), n.as_bytes()).expect("stage");
        }
        batch
            .commit_then(&d.join("result.json"), b"{}")
            .expect("commit");
        for n in names {
            assert_eq!(std::fs::read(d.join(n)).expect("read"), n.as_bytes());
        }
        assert_eq!(std::fs::read(d.join("result.json")).expect("read"), b"{}");
        assert_eq!(
            std::fs::read_dir(&d).expect("list").count(),
            names.len() + 1
        );
        let _ = std::fs::remove_dir_all(&d);
    }
}
