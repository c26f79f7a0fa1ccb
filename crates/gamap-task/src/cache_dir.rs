//! The user cache folder shared by the attribute cache and downloaded models:
//! `$GAMAP_CACHE_DIR`, else `$XDG_CACHE_HOME/gamap`, else `~/.cache/gamap`.

use std::path::PathBuf;

/// The gamap user cache root, or `None` when no variable says where it could be.
fn user_cache_root() -> Option<PathBuf> {
    let var = |name: &str| {
        std::env::var_os(name)
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
    };
    var("GAMAP_CACHE_DIR")
        .or_else(|| var("XDG_CACHE_HOME").map(|d| d.join("gamap")))
        .or_else(|| var("HOME").map(|d| d.join(".cache").join("gamap")))
}

/// `sub` inside the user cache root (e.g. "attributes", "models").
pub fn user_cache_dir(sub: &str) -> Option<PathBuf> {
    user_cache_root().map(|root| root.join(sub))
}
