//! The API token: generated at first start and kept with mode 0600 in the
//! data directory, or given with `--token`.

use std::io::{Read, Write};
use std::path::Path;

pub const TOKEN_FILE: &str = "api-token";

/// The token to use and whether it was just created (so it is printed once).
pub fn token(data_dir: &Path, given: Option<&str>) -> std::io::Result<(String, bool)> {
    if let Some(t) = given {
        if t.len() < 8 || !t.chars().all(|c| c.is_ascii_graphic()) {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                "--token must be at least 8 printable characters",
            ));
        }
        return Ok((t.to_string(), false));
    }
    let path = data_dir.join(TOKEN_FILE);
    if let Ok(t) = std::fs::read_to_string(&path) {
        let t = t.trim().to_string();
        if t.len() >= 8 {
            return Ok((t, false));
        }
    }
    let mut raw = [0u8; 16];
    std::fs::File::open("/dev/urandom")?.read_exact(&mut raw)?;
    let t: String = raw.iter().map(|b| format!("{b:02x}")).collect();
    use std::os::unix::fs::OpenOptionsExt;
    let mut f = std::fs::OpenOptions::new().write(true).create(true).truncate(true).mode(0o600).open(&path)?;
    f.write_all(t.as_bytes())?;
    Ok((t, true))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;

    #[test]
    fn a_new_token_is_stored_private_and_reused() {
        let dir = std::env::temp_dir().join(format!("vetor-tok-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (t, new) = token(&dir, None).unwrap();
        assert!(new && t.len() == 32);
        let mode = std::fs::metadata(dir.join(TOKEN_FILE)).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o600);
        assert_eq!(token(&dir, None).unwrap(), (t, false));
        assert!(token(&dir, Some("short")).is_err());
        std::fs::remove_dir_all(&dir).ok();
    }
}
