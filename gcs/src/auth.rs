//! The API token: from `--token-file`, the `GCS_TOKEN` environment variable
//! or `--token` (in that order), else the data directory's `api-token`,
//! created at first start with mode 0600. A token file must be a regular
//! file that only its owner can read: one behind a symbolic link or with a
//! looser mode is refused, not used.

use std::io::{Read, Write};
use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
use std::path::Path;

pub const TOKEN_FILE: &str = "api-token";
/// The environment variable read for the token (out of `ps`'s sight).
pub const TOKEN_ENV: &str = "GCS_TOKEN";

/// Where the token comes from.
#[derive(Clone, Copy, Debug, Default)]
pub struct Sources<'a> {
    pub file: Option<&'a Path>,
    pub env: Option<&'a str>,
    pub arg: Option<&'a str>,
}

fn invalid(msg: String) -> std::io::Error {
    std::io::Error::new(std::io::ErrorKind::InvalidInput, msg)
}

fn check_token(t: &str, what: &str) -> std::io::Result<String> {
    if t.len() < 8 || !t.chars().all(|c| c.is_ascii_graphic()) {
        return Err(invalid(format!("{what}: the token must be at least 8 printable ASCII characters")));
    }
    Ok(t.to_string())
}

/// Read a token file, refusing a symbolic link or a mode beyond 0600.
pub fn read_private(path: &Path) -> std::io::Result<String> {
    let p = path.display();
    let meta = std::fs::symlink_metadata(path).map_err(|e| std::io::Error::new(e.kind(), format!("{p}: {e}")))?;
    if meta.file_type().is_symlink() {
        return Err(invalid(format!("{p} is a symbolic link; refused (use the file itself)")));
    }
    if !meta.is_file() {
        return Err(invalid(format!("{p} is not a regular file")));
    }
    let mode = meta.permissions().mode() & 0o777;
    if mode & 0o077 != 0 {
        return Err(invalid(format!("{p} has mode {mode:04o}: others may read the token; `chmod 600 {p}`")));
    }
    let t = std::fs::read_to_string(path).map_err(|e| std::io::Error::new(e.kind(), format!("{p}: {e}")))?;
    check_token(t.trim(), &p.to_string())
}

/// The token to use and whether it was just created (so it is printed once).
pub fn token(data_dir: &Path, given: Sources<'_>) -> std::io::Result<(String, bool)> {
    if let Some(f) = given.file {
        return Ok((read_private(f)?, false));
    }
    if let Some(t) = given.env {
        return Ok((check_token(t, TOKEN_ENV)?, false));
    }
    if let Some(t) = given.arg {
        return Ok((check_token(t, "--token")?, false));
    }
    let path = data_dir.join(TOKEN_FILE);
    if std::fs::symlink_metadata(&path).is_ok() {
        return Ok((read_private(&path)?, false));
    }
    let mut raw = [0u8; 16];
    std::fs::File::open("/dev/urandom")?.read_exact(&mut raw)?;
    let t: String = raw.iter().map(|b| format!("{b:02x}")).collect();
    // create_new: never through a link planted since the check above.
    let mut f = std::fs::OpenOptions::new().write(true).create_new(true).mode(0o600).open(&path)?;
    f.write_all(t.as_bytes())?;
    Ok((t, true))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("vetor-tok-{name}-{}", std::process::id()));
        std::fs::remove_dir_all(&d).ok();
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_new_token_is_stored_private_and_reused() {
        let dir = dir("new");
        let (t, new) = token(&dir, Sources::default()).unwrap();
        assert!(new && t.len() == 32);
        let mode = std::fs::metadata(dir.join(TOKEN_FILE)).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o600);
        assert_eq!(token(&dir, Sources::default()).unwrap(), (t, false));
        assert!(token(&dir, Sources { arg: Some("short"), ..Default::default() }).is_err());
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn sources_in_order_file_env_arg() {
        let dir = dir("order");
        let f = dir.join("tok");
        std::fs::OpenOptions::new().write(true).create_new(true).mode(0o600).open(&f).unwrap();
        std::fs::write(&f, "from-the-file\n").unwrap();
        let all = Sources { file: Some(&f), env: Some("from-the-env"), arg: Some("from-the-arg") };
        assert_eq!(token(&dir, all).unwrap().0, "from-the-file");
        assert_eq!(token(&dir, Sources { file: None, ..all }).unwrap().0, "from-the-env");
        assert_eq!(token(&dir, Sources { arg: Some("from-the-arg"), ..Default::default() }).unwrap().0, "from-the-arg");
        assert!(!dir.join(TOKEN_FILE).exists(), "a given token writes no file");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_loose_or_linked_token_file_is_refused() {
        let dir = dir("loose");
        let path = dir.join(TOKEN_FILE);
        std::fs::write(&path, "0123456789abcdef").unwrap();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
        let err = token(&dir, Sources::default()).unwrap_err().to_string();
        assert!(err.contains("mode 0644") && err.contains("chmod 600"), "{err}");
        // Still 0644 and unchanged: nothing was rewritten.
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "0123456789abcdef");
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
        let link = dir.join("link");
        std::os::unix::fs::symlink(&path, &link).unwrap();
        let err = token(&dir, Sources { file: Some(&link), ..Default::default() }).unwrap_err().to_string();
        assert!(err.contains("symbolic link"), "{err}");
        // A link in the data directory's place is refused too, not followed.
        std::fs::remove_file(&path).unwrap();
        std::os::unix::fs::symlink(dir.join("elsewhere"), &path).unwrap();
        let err = token(&dir, Sources::default()).unwrap_err().to_string();
        assert!(err.contains("symbolic link"), "{err}");
        assert!(!dir.join("elsewhere").exists());
        std::fs::remove_dir_all(&dir).ok();
    }
}
