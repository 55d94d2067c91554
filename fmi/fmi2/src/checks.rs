//! Value checks for the variable table's `.check(..)` that several models share.

/// A Real that must be above zero (the FMU's error says "must be positive").
pub fn positive(x: &f64) -> Result<(), String> {
    if *x > 0.0 {
        Ok(())
    } else {
        Err("must be positive".into())
    }
}
