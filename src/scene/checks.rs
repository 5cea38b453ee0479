//! The checks every scene value passes, each error naming the key, the value and the allowed
//! range.

use glam::Vec3;

use crate::error::{Error, Result};

pub(crate) fn check_finite(key: &str, v: f32) -> Result<()> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(Error::invalid(key, v, "must be a finite number"))
    }
}

pub(crate) fn check_finite3(key: &str, v: Vec3) -> Result<()> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(Error::invalid(
            key,
            format!("{:?}", v.to_array()),
            "every component must be a finite number",
        ))
    }
}

pub(crate) fn check_positive(key: &str, v: f32) -> Result<()> {
    check_finite(key, v)?;
    if v > 0.0 {
        Ok(())
    } else {
        Err(Error::invalid(key, v, "must be > 0"))
    }
}

pub(crate) fn check_non_negative(key: &str, v: f32) -> Result<()> {
    check_finite(key, v)?;
    if v >= 0.0 {
        Ok(())
    } else {
        Err(Error::invalid(key, v, "must be >= 0"))
    }
}

pub(crate) fn check_unit_interval(key: &str, v: f32) -> Result<()> {
    check_finite(key, v)?;
    if (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err(Error::invalid(key, v, "must be in [0, 1]"))
    }
}
