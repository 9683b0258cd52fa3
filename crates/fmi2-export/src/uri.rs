//! fmuResourceLocation as importers send it: file:///p, file:/p, file://localhost/p,
//! file://host/p is refused, percent-encoded characters decoded, trailing slash or not.

use std::path::PathBuf;

pub fn resource_dir(uri: &str) -> Result<PathBuf, String> {
    let rest = uri
        .strip_prefix("file:")
        .ok_or_else(|| format!("resource location '{uri}' is not a file: URI"))?;
    let path = if let Some(after) = rest.strip_prefix("//") {
        // file://authority/path: only an empty authority or localhost names this machine.
        let slash = after.find('/').unwrap_or(after.len());
        let (host, path) = after.split_at(slash);
        if !(host.is_empty() || host.eq_ignore_ascii_case("localhost")) {
            return Err(format!("resource location '{uri}' names a remote host '{host}'"));
        }
        path
    } else {
        rest
    };
    if !path.starts_with('/') {
        return Err(format!("resource location '{uri}' is not an absolute path"));
    }
    let decoded = percent_encoding::percent_decode_str(path)
        .decode_utf8()
        .map_err(|e| format!("resource location '{uri}' is not valid UTF-8 after decoding: {e}"))?;
    // Trailing slashes go, but the root stays the root.
    let trimmed = decoded.trim_end_matches('/');
    Ok(PathBuf::from(if trimmed.is_empty() { "/" } else { trimmed }))
}

#[cfg(test)]
mod tests {
    use super::resource_dir;
    use std::path::Path;

    #[test]
    fn every_form_importers_send() {
        for uri in [
            "file:///tmp/my fmu/resources",
            "file:///tmp/my%20fmu/resources/",
            "file:/tmp/my%20fmu/resources",
            "file:/tmp/my fmu/resources/",
            "file://localhost/tmp/my%20fmu/resources",
        ] {
            assert_eq!(resource_dir(uri).unwrap(), Path::new("/tmp/my fmu/resources"), "{uri}");
        }
    }

    #[test]
    fn refuses_what_is_not_a_local_file() {
        assert!(resource_dir("http://x/y").is_err());
        assert!(resource_dir("file://server/share").is_err());
        assert!(resource_dir("file:relative/path").is_err());
        assert_eq!(resource_dir("file:///").unwrap(), Path::new("/"));
    }
}
