//! Value parsers for flags with a valid range: a value outside it is
//! refused by the parser with the range named, never clamped in silence.

/// Largest image or depth side accepted, in pixels.
pub const MAX_IMAGE_SIDE: u32 = 16_384;

/// A `usize` flag in `lo..=hi`.
pub fn count(lo: usize, hi: usize) -> impl Fn(&str) -> Result<usize, String> + Clone {
    move |s| {
        let v: usize = s
            .trim()
            .parse()
            .map_err(|_| format!("{s:?} is not a whole number"))?;
        if (lo..=hi).contains(&v) {
            Ok(v)
        } else {
            Err(format!("{v} is outside {lo}..={hi}"))
        }
    }
}

/// An image or depth side: 1 to [`MAX_IMAGE_SIDE`] pixels.
pub fn side(s: &str) -> Result<u32, String> {
    count(1, MAX_IMAGE_SIDE as usize)(s).map(|v| v as u32)
}

/// Supersampling per axis: odd, so that one sample sits on the pixel centre.
pub fn odd_supersample(s: &str) -> Result<u32, String> {
    let v = count(1, 15)(s)?;
    if v % 2 == 0 {
        return Err(format!(
            "{v} is even; supersampling must be odd (1, 3, 5, ... 15)"
        ));
    }
    Ok(v as u32)
}

/// Worker threads: 1 to four times the cores (more only thrash, and a huge
/// count takes minutes to spawn).
pub fn threads(s: &str) -> Result<usize, String> {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    count(1, 4 * cores)(s).map_err(|e| format!("{e} (4 threads per core at most; {cores} cores)"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_are_enforced_with_the_range_named() {
        assert_eq!(count(2, 5)("2"), Ok(2));
        assert_eq!(count(2, 5)("5"), Ok(5));
        assert_eq!(count(2, 5)("6"), Err("6 is outside 2..=5".into()));
        assert!(
            count(2, 5)("-1")
                .unwrap_err()
                .contains("not a whole number")
        );
        assert_eq!(side("640"), Ok(640));
        assert!(side("0").unwrap_err().contains("1..=16384"));
        assert_eq!(odd_supersample("3"), Ok(3));
        assert!(odd_supersample("2").unwrap_err().contains("even"));
        assert!(odd_supersample("17").is_err());
        assert_eq!(threads("1"), Ok(1));
        assert!(threads("10000").unwrap_err().contains("per core"));
        assert!(threads("0").is_err());
    }
}
