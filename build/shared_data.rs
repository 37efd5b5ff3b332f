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
    let required = match std::env::var("SCREWSPLAT_REQUIRE_SHARED").as_deref() {
        Ok("1") => true,
        Ok("0") | Ok("") | Err(std::env::VarError::NotPresent) => false,
        Ok(other) => panic!("SCREWSPLAT_REQUIRE_SHARED must be 1 or 0, not {other:?}"),
        Err(std::env::VarError::NotUnicode(v)) => {
            panic!("SCREWSPLAT_REQUIRE_SHARED must be 1 or 0, not {v:?}")
        }
    };
    if shared.is_dir() {
        println!("cargo::rerun-if-changed={}", shared.display());
    } else {
        // A path that does not exist would make cargo rerun this script,
        // and rebuild the crate and all above it, on every build; the
        // script itself is watched instead, so data added later takes a
        // rebuild of these crates (or the variable) to be seen.
        println!("cargo::rerun-if-changed=../../build/shared_data.rs");
        if !required {
            println!("cargo::rustc-cfg=shared_missing");
        }
    }
}
