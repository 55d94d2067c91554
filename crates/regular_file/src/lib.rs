//! Reads a file an FMU is pointed to by a parameter or finds in its resources (an arm
//! description, a network's weights), such that the call returns: opening a FIFO blocks
//! until a writer comes, and a device such as /dev/zero never ends. Both are refused from
//! the file's metadata, before it is opened; a regular file is read up to [`SIZE_LIMIT`].
//!
//! The errors are `std::io::Error`s, like those of `std::fs::read_to_string`, and do not
//! repeat the path: the callers' messages name it.

use std::io::{self, Read};
use std::path::Path;

/// The largest file read: the shipped descriptions have some 8 kB and the shipped weights
/// some 110 kB; a file a hundred times larger is not one of them.
pub const SIZE_LIMIT: u64 = 16 * 1024 * 1024;

/// What a file that is not a regular one is, for the refusal.
fn kind(file_type: std::fs::FileType) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    if file_type.is_dir() {
        "a folder"
    } else if file_type.is_fifo() {
        "a FIFO (named pipe)"
    } else if file_type.is_char_device() {
        "a character device"
    } else if file_type.is_block_device() {
        "a block device"
    } else if file_type.is_socket() {
        "a socket"
    } else {
        "not a file"
    }
}

fn too_large(size: impl std::fmt::Display) -> io::Error {
    io::Error::new(
        io::ErrorKind::InvalidData,
        format!(
            "{size} bytes, more than the {SIZE_LIMIT} bytes ({} MiB) read",
            SIZE_LIMIT >> 20
        ),
    )
}

/// The text of the regular file `path` (links followed), or an error that says why not:
/// it does not exist, is not a regular file (not opened), is larger than [`SIZE_LIMIT`]
/// (not read), or is not UTF-8.
pub fn read_to_string(path: &Path) -> io::Result<String> {
    let metadata = std::fs::metadata(path)?;
    if !metadata.is_file() {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!(
                "{}, not a regular file: not opened",
                kind(metadata.file_type())
            ),
        ));
    }
    if metadata.len() > SIZE_LIMIT {
        return Err(too_large(metadata.len()));
    }
    // The file may grow between the metadata and the read: the limit holds for the read too.
    let mut text = String::new();
    std::fs::File::open(path)?
        .take(SIZE_LIMIT + 1)
        .read_to_string(&mut text)?;
    if text.len() as u64 > SIZE_LIMIT {
        return Err(too_large(format!("more than {SIZE_LIMIT}")));
    }
    Ok(text)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    /// A new empty folder for one test (tests run in parallel).
    fn folder(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("regular_file_{name}_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn a_regular_file_is_read_through_a_link() {
        let dir = folder("regular");
        std::fs::write(dir.join("a.toml"), "name = 'x'\n").unwrap();
        std::os::unix::fs::symlink(dir.join("a.toml"), dir.join("link.toml")).unwrap();
        assert_eq!(
            read_to_string(&dir.join("link.toml")).unwrap(),
            "name = 'x'\n"
        );
        let missing = read_to_string(&dir.join("missing.toml")).unwrap_err();
        assert_eq!(missing.kind(), io::ErrorKind::NotFound);
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn a_fifo_is_refused_without_opening_it() {
        // Opening a FIFO without a writer blocks: that this test returns is the point.
        let dir = folder("fifo");
        let fifo = dir.join("pipe");
        let made = std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap();
        assert!(made.success());
        let error = read_to_string(&fifo).unwrap_err().to_string();
        assert!(
            error.contains("FIFO") && error.contains("not opened"),
            "{error}"
        );
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn devices_and_folders_are_refused() {
        for device in ["/dev/zero", "/dev/urandom"] {
            let error = read_to_string(Path::new(device)).unwrap_err().to_string();
            assert!(
                error.contains("a character device, not a regular file"),
                "{device}: {error}"
            );
        }
        let error = read_to_string(&std::env::temp_dir())
            .unwrap_err()
            .to_string();
        assert!(error.contains("a folder, not a regular file"), "{error}");
    }

    #[test]
    fn a_file_beyond_the_limit_is_refused_unread() {
        let dir = folder("large");
        let large = dir.join("large.json");
        // A sparse file: its size is beyond the limit without writing it.
        std::fs::File::create(&large)
            .unwrap()
            .set_len(SIZE_LIMIT + 1)
            .unwrap();
        let error = read_to_string(&large).unwrap_err().to_string();
        assert!(
            error.contains(&format!(
                "{} bytes, more than the {SIZE_LIMIT}",
                SIZE_LIMIT + 1
            )),
            "{error}"
        );
        std::fs::File::create(&large)
            .unwrap()
            .set_len(SIZE_LIMIT)
            .unwrap();
        assert_eq!(read_to_string(&large).unwrap().len() as u64, SIZE_LIMIT);
        std::fs::remove_dir_all(dir).unwrap();
    }
}
