//! The crate's error and status types.
//!
//! Errors are small `Copy` enums so that embedded code can return and match them
//! without allocation; statuses report what a step did with its inputs.

use core::fmt;

/// Why a setting, a buffer or a call was rejected.
#[non_exhaustive]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AdaptError {
    /// A setting lies outside its valid range.
    InvalidSetting {
        /// The setting's field name.
        name: &'static str,
        /// What the value must satisfy.
        requirement: &'static str,
    },
    /// Two buffers or a buffer and a setting disagree in length.
    LengthMismatch {
        /// The length required.
        expected: usize,
        /// The length given.
        found: usize,
    },
    /// Recorded data or an initial value is NaN or infinite.
    NonFinite,
    /// A buffer or a data set is empty.
    Empty,
}

impl fmt::Display for AdaptError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            AdaptError::InvalidSetting { name, requirement } => {
                write!(f, "invalid setting `{name}`: must be {requirement}")
            }
            AdaptError::LengthMismatch { expected, found } => {
                write!(f, "length mismatch: expected {expected}, found {found}")
            }
            AdaptError::NonFinite => f.write_str("a value is NaN or infinite"),
            AdaptError::Empty => f.write_str("a buffer or data set is empty"),
        }
    }
}

impl core::error::Error for AdaptError {}

/// `Err(InvalidSetting)` unless `ok`.
pub(crate) fn require(
    ok: bool,
    name: &'static str,
    requirement: &'static str,
) -> Result<(), AdaptError> {
    if ok {
        Ok(())
    } else {
        Err(AdaptError::InvalidSetting { name, requirement })
    }
}

/// What a step did with the values it was given.
#[non_exhaustive]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum StepStatus {
    /// Every input was finite and the state was updated normally.
    #[default]
    Ok,
    /// An input was NaN or infinite: the state was left unchanged and the output is the
    /// last good one.
    HeldNonFinite,
    /// The output hit a limit (PID and ILC output limits, θ projection bounds).
    Saturated,
}
