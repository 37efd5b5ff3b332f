//! pycolmap, COLMAP's own bindings, as the independent writer of COLMAP
//! models in the tests of several crates (included with `#[path]`).

#![allow(dead_code)]

use std::path::Path;
use std::process::Command;

/// Whether `python3` with pycolmap runs; `false` after saying that `test`
/// is skipped. Where `SCREWSPLAT_REQUIRE_PYTHON` is set (CI), a missing
/// pycolmap fails the test instead.
pub fn available(test: &str) -> bool {
    let ok = Command::new("python3")
        .args(["-c", "import pycolmap"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        assert!(
            std::env::var_os("SCREWSPLAT_REQUIRE_PYTHON").is_none(),
            "{test}: python3 with pycolmap is required (SCREWSPLAT_REQUIRE_PYTHON is set) but \
             `python3 -c 'import pycolmap'` fails: pip install pycolmap"
        );
        eprintln!("{test}: SKIPPED: python3 with pycolmap is not available (pip install pycolmap)");
    }
    ok
}

/// Writes the model `spec` (JSON, see `write_model.py`) with pycolmap into
/// `out/text` and `out/binary`.
pub fn write_model(spec: &str, out: &Path) {
    std::fs::create_dir_all(out).unwrap();
    let spec_path = out.join("spec.json");
    std::fs::write(&spec_path, spec).unwrap();
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../data/tests/colmap/write_model.py"
    );
    let o = Command::new("python3")
        .arg(script)
        .arg(&spec_path)
        .arg(out)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "write_model.py failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}
