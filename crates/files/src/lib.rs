//! The one way every crate writes a result file: through a temporary file
//! in the same folder, flushed and synced, renamed over the target, and the
//! folder synced, so that a reader never sees half a file and a process
//! killed at any instant leaves either the previous file or the new one.

#![warn(missing_docs)]

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Why a file could not be written; the previous file, if any, is intact.
#[derive(Debug, thiserror::Error)]
#[error("{}: {action}: {source}", path.display())]
pub struct WriteError {
    /// The file concerned (the target, or the folder of its temporary
    /// file).
    pub path: PathBuf,
    /// What was being done.
    pub action: &'static str,
    /// The underlying error.
    #[source]
    pub source: std::io::Error,
}

/// Start of the name of every temporary file this crate makes, so that
/// those a killed process left behind can be told apart and removed.
pub const TEMP_PREFIX: &str = ".screwsplat-tmp-";

/// Removes the temporary files a killed writer left in `dir`; returns how
/// many. Call it only where no other process writes into `dir` (a locked
/// run folder): a live writer's temporary file would go too.
pub fn remove_stale_temporaries(dir: &Path) -> std::io::Result<usize> {
    let mut n = 0;
    for e in std::fs::read_dir(dir)? {
        let e = e?;
        let is_temp = e
            .file_name()
            .to_str()
            .is_some_and(|name| name.starts_with(TEMP_PREFIX));
        if is_temp && e.file_type()?.is_file() {
            std::fs::remove_file(e.path())?;
            n += 1;
        }
    }
    Ok(n)
}

/// Checks, before any work, that a file can be written at `path` later:
/// that it is not a folder and that its folder exists (it is created when
/// missing) and takes new files.
pub fn check_writable(path: &Path) -> Result<(), WriteError> {
    let err = |action, source| WriteError {
        path: path.to_path_buf(),
        action,
        source,
    };
    if path.is_dir() {
        return Err(err(
            "cannot write",
            std::io::Error::new(std::io::ErrorKind::IsADirectory, "it is a folder"),
        ));
    }
    let dir = folder_of(path);
    std::fs::create_dir_all(dir).map_err(|e| err("cannot create the folder of", e))?;
    temp_in(dir).map_err(|e| err("cannot create a file beside", e))?;
    Ok(())
}

fn temp_in(dir: &Path) -> std::io::Result<tempfile::NamedTempFile> {
    tempfile::Builder::new()
        .prefix(TEMP_PREFIX)
        .tempfile_in(dir)
}

/// Writes `bytes` to `path` atomically and durably.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    write_atomic_with(path, |w| w.write_all(bytes))
}

/// Writes what `fill` writes to `path` atomically and durably, without
/// holding the whole file in memory.
pub fn write_atomic_with(
    path: &Path,
    fill: impl FnOnce(&mut BufWriter<&File>) -> std::io::Result<()>,
) -> Result<(), WriteError> {
    let err = |action, source| WriteError {
        path: path.to_path_buf(),
        action,
        source,
    };
    if path.file_name().is_none() {
        return Err(err(
            "cannot write",
            std::io::Error::new(std::io::ErrorKind::InvalidInput, "not a file name"),
        ));
    }
    // The rename is atomic only within one file system, hence the target's
    // own folder.
    let dir = folder_of(path);
    let tmp = temp_in(dir).map_err(|e| err("cannot create a file beside", e))?;
    {
        let mut w = BufWriter::new(tmp.as_file());
        fill(&mut w).map_err(|e| err("cannot write", e))?;
        w.flush().map_err(|e| err("cannot write", e))?;
    }
    tmp.as_file()
        .sync_all()
        .map_err(|e| err("cannot sync", e))?;
    // Temporary files are private (0600); a result file should be as
    // readable as one written directly.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        tmp.as_file()
            .set_permissions(std::fs::Permissions::from_mode(0o644))
            .map_err(|e| err("cannot set permissions of", e))?;
    }
    tmp.persist(path)
        .map_err(|e| err("cannot rename into place", e.error))?;
    sync_folder(dir);
    Ok(())
}

fn folder_of(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// Syncs the folder so that the rename itself survives a power cut; where
/// the platform cannot, the file is still whole.
fn sync_folder(dir: &Path) {
    #[cfg(unix)]
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
    #[cfg(not(unix))]
    let _ = dir;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stale_temporaries_are_removed_and_unwritable_places_found() {
        let dir = tempfile::tempdir().unwrap();
        let stale = dir.path().join(format!("{TEMP_PREFIX}abc123"));
        std::fs::write(&stale, b"half").unwrap();
        std::fs::write(dir.path().join("keep.json"), b"{}").unwrap();
        assert_eq!(remove_stale_temporaries(dir.path()).unwrap(), 1);
        assert!(!stale.exists() && dir.path().join("keep.json").exists());
        check_writable(&dir.path().join("new/sub/out.json")).unwrap();
        assert!(dir.path().join("new/sub").is_dir());
        assert_eq!(
            std::fs::read_dir(dir.path().join("new/sub"))
                .unwrap()
                .count(),
            0
        );
        let e = check_writable(dir.path()).unwrap_err().to_string();
        assert!(e.contains("it is a folder"), "{e}");
        let e = check_writable(&dir.path().join("keep.json/out.json"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("cannot create the folder of"), "{e}");
    }

    #[test]
    fn replaces_and_leaves_no_temporary_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.txt");
        write_atomic(&p, b"first").unwrap();
        write_atomic(&p, b"second").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"second");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(&p).unwrap().permissions().mode();
            assert_eq!(mode & 0o777, 0o644);
        }
    }

    #[test]
    fn a_failed_write_keeps_the_previous_file_and_names_the_path() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.bin");
        write_atomic(&p, b"old").unwrap();
        let e = write_atomic_with(&p, |w| {
            w.write_all(b"half")?;
            Err(std::io::Error::other("disk full"))
        })
        .unwrap_err();
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        let text = e.to_string();
        assert!(
            text.contains("a.bin") && text.contains("disk full"),
            "{text}"
        );
        let missing = dir.path().join("no/such/folder/a.txt");
        let e = write_atomic(&missing, b"x").unwrap_err().to_string();
        assert!(e.contains("no/such/folder"), "{e}");
        assert!(write_atomic(Path::new("/"), b"x").is_err());
    }
}
