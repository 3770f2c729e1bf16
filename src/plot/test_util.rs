//! Helpers of the plot tests: a scratch folder and a check that a PNG is a real picture.
use std::path::{Path, PathBuf};

/// A fresh folder under the system temp dir for one test, removed when dropped.
pub(super) struct TmpDir(PathBuf);

impl TmpDir {
    pub(super) fn join(&self, p: &str) -> PathBuf {
        self.0.join(p)
    }
}

impl Drop for TmpDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

pub(super) fn tmp_dir(test: &str) -> TmpDir {
    let d = std::env::temp_dir().join(format!("serl-plot-{}-{test}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    TmpDir(d)
}

/// Decodes a PNG and checks it is a real, non-blank picture of the expected size: at least
/// 5 kB, with many non-white pixels and several colours.
pub(super) fn check_png(path: &Path, size: Option<(u32, u32)>) {
    let bytes = std::fs::read(path).unwrap();
    assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"), "not a PNG");
    assert!(
        bytes.len() > 5_000,
        "suspiciously small PNG: {} B",
        bytes.len()
    );
    let mut reader = png::Decoder::new(std::io::Cursor::new(bytes))
        .read_info()
        .unwrap();
    let mut img = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut img).unwrap();
    if let Some(size) = size {
        assert_eq!((info.width, info.height), size);
    }
    let px: Vec<&[u8]> = img[..info.buffer_size()].chunks(3).collect();
    let non_white = px.iter().filter(|p| **p != [255, 255, 255]).count();
    assert!(
        non_white > px.len() / 100,
        "almost blank: {non_white} non-white pixels"
    );
    let mut colours: Vec<&[u8]> = px.clone();
    colours.sort();
    colours.dedup();
    assert!(colours.len() > 10, "only {} colours", colours.len());
}
