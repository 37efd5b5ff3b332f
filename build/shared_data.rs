//! Build script of the crates whose tests read the sample data beside the
//! repository (`../shared`): where that folder is absent, those tests are
//! compiled as ignored, with the reason, instead of passing without
//! checking anything; with `SCREWSPLAT_REQUIRE_SHARED=1` (as CI sets) they
//! stay in and fail with a message naming what is missing.

use std::path::Path;

fn main() {
    let manifest = std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR");
    let shared = Path::new(&manifest).join("../../../shared");
    println!("cargo::rustc-check-cfg=cfg(shared_missing)");
    println!("cargo::rerun-if-env-changed=SCREWSPLAT_REQUIRE_SHARED");
    println!("cargo::rerun-if-changed={}", shared.display());
    let required = std::env::var("SCREWSPLAT_REQUIRE_SHARED").is_ok_and(|v| v == "1");
    if !shared.is_dir() && !required {
        println!("cargo::rustc-cfg=shared_missing");
    }
}
