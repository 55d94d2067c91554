//! What the integration tests share.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// A resources folder laid out as the FMU's (arms/, weights/), linked into the source
/// tree; a new one at each call (`name` and a counter), as tests run in parallel.
pub fn resources(name: &str) -> PathBuf {
    static MADE: AtomicUsize = AtomicUsize::new(0);
    let n = MADE.fetch_add(1, Ordering::Relaxed);
    let crate_dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = std::env::temp_dir().join(format!(
        "nn_adaptive_ctrl_{name}_{}_{n}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    std::os::unix::fs::symlink(arm::shipped_dir(), dir.join("arms")).unwrap();
    std::os::unix::fs::symlink(crate_dir.join("weights"), dir.join("weights")).unwrap();
    dir
}
