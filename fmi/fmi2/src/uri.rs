//! The `fmuResourceLocation` argument of `fmi2Instantiate`: a URI (RFC 3986) of the
//! resources folder. Only `file` URIs name a local folder.

use std::path::PathBuf;

fn percent_decode(text: &str) -> Result<String, String> {
    let bytes = text.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' {
            let hex = bytes
                .get(i + 1..i + 3)
                .and_then(|h| std::str::from_utf8(h).ok())
                .and_then(|h| u8::from_str_radix(h, 16).ok())
                .ok_or_else(|| format!("bad percent escape at byte {i} of '{text}'"))?;
            out.push(hex);
            i += 3;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    String::from_utf8(out).map_err(|_| format!("'{text}' does not decode to UTF-8"))
}

/// The local folder named by a `file` URI: `file:///abs/path`, `file://localhost/abs/path`
/// or `file:/abs/path`, with percent-encoded characters decoded.
pub fn resource_dir(uri: &str) -> Result<PathBuf, String> {
    // URI schemes are case-insensitive (RFC 3986, 3.1).
    let rest = match uri.get(..5) {
        Some(scheme) if scheme.eq_ignore_ascii_case("file:") => Some(&uri[5..]),
        _ => None,
    };
    let Some(rest) = rest else {
        return Err(format!(
            "resource location '{uri}' is not a file URI; only local resources are supported"
        ));
    };
    let path = if let Some(after) = rest.strip_prefix("//") {
        // An authority follows: empty or localhost for a local file.
        let slash = after.find('/').unwrap_or(after.len());
        let (host, path) = after.split_at(slash);
        if !(host.is_empty() || host.eq_ignore_ascii_case("localhost")) {
            return Err(format!(
                "resource location '{uri}' names host '{host}'; only local files are supported"
            ));
        }
        path
    } else {
        rest
    };
    if !path.starts_with('/') {
        return Err(format!("resource location '{uri}' has no absolute path"));
    }
    Ok(PathBuf::from(percent_decode(path)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decodes_the_forms_masters_send() {
        let want = PathBuf::from("/tmp/a b/ré/resources");
        assert_eq!(
            resource_dir("file:///tmp/a%20b/r%C3%A9/resources").unwrap(),
            want
        );
        assert_eq!(
            resource_dir("file:/tmp/a%20b/r%C3%A9/resources").unwrap(),
            want
        );
        assert_eq!(
            resource_dir("file://localhost/tmp/a%20b/r%C3%A9/resources").unwrap(),
            want
        );
        // Unencoded characters are taken as they are, as some masters send them.
        assert_eq!(resource_dir("file:///tmp/a b/ré/resources").unwrap(), want);
        assert_eq!(
            resource_dir("FILE:///tmp/a%20b/r%C3%A9/resources").unwrap(),
            want
        );
    }

    #[test]
    fn refuses_what_is_not_a_local_folder() {
        assert!(resource_dir("http://example.org/r").is_err());
        assert!(resource_dir("file://server/share").is_err());
        assert!(resource_dir("file:relative/path").is_err());
        assert!(resource_dir("file:///bad%2").is_err());
        assert!(resource_dir("file:///bad%ff%fe").is_err());
    }
}
