//! Files written whole or not at all: to a temporary beside the target,
//! synced, then renamed over it, so a crash, a full disk or a failed write
//! leaves the old file (or none) and never half of a new one. The one way
//! the workspace writes a file it may be asked to read back.

use std::path::{Path, PathBuf};

/// The temporary `path` is written through: `NAME.tmp` beside it.
pub fn temporary_for(path: &Path) -> PathBuf {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    PathBuf::from(tmp)
}

/// Write `bytes` to `path` atomically (its directory must exist).
pub fn write_atomic(path: &Path, bytes: impl AsRef<[u8]>) -> std::io::Result<()> {
    write_atomic_with(path, |tmp| {
        use std::io::Write;
        let mut f = std::fs::File::create(tmp)?;
        f.write_all(bytes.as_ref())?;
        f.sync_all()
    })
}

/// Let `write` fill the temporary file (another library's writer, say),
/// then rename it over `path`; on failure the temporary is removed.
pub fn write_atomic_with<E: From<std::io::Error>>(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), E>,
) -> Result<(), E> {
    let tmp = temporary_for(path);
    let result = write(&tmp).and_then(|()| std::fs::rename(&tmp, path).map_err(E::from));
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("vetor-files-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn a_file_is_replaced_whole_and_a_missing_directory_is_an_error() {
        let d = dir("replace");
        let p = d.join("sub/record.csv");
        assert!(write_atomic(&p, b"old").is_err());
        assert!(!p.exists() && !temporary_for(&p).exists());
        std::fs::create_dir_all(d.join("sub")).unwrap();
        write_atomic(&p, b"old").unwrap();
        write_atomic(&p, b"new").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"new");
        assert!(!temporary_for(&p).exists());
    }

    #[test]
    fn a_failed_write_keeps_the_old_file_and_leaves_no_temporary() {
        let d = dir("fail");
        std::fs::create_dir_all(&d).unwrap();
        let p = d.join("record.csv");
        write_atomic(&p, b"old").unwrap();
        let e = write_atomic_with(&p, |tmp| {
            std::fs::write(tmp, b"half")?;
            Err(std::io::Error::other("disk full"))
        });
        assert_eq!(e.unwrap_err().to_string(), "disk full");
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        assert!(!temporary_for(&p).exists());
        // A path that is a directory cannot be replaced: an error, not a panic.
        assert!(write_atomic(&d, b"x").is_err());
    }
}
