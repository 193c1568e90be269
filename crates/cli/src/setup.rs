//! Why a scenario's setup cannot run: the error every scenario module (`grub`,
//! `king_louie`, `carr`) returns from its `validate` and `run` functions.

/// Why a setup cannot run.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    /// A field is out of range; the message starts with the field's name.
    #[error("{field}: {message}")]
    Invalid {
        /// The field.
        field: &'static str,
        /// What is wrong.
        message: String,
    },
    /// The MPC refused its problem.
    #[error("MPC setup: {0}")]
    Mpc(softctl_mpc::MpcError),
    /// The MRAC refused its settings.
    #[error("MRAC setup: {0}")]
    Mrac(softctl_adapt::AdaptError),
    /// A PID or ILC baseline refused its settings.
    #[error("baseline setup: {0}")]
    Baseline(softctl_adapt::AdaptError),
    /// The identification refused its data or settings.
    #[error("identification: {0}")]
    Identify(softctl_adapt::AdaptError),
    /// The operating point has no equilibrium (the truth plant's Newton solve failed).
    #[error("operating point: the plant has no equilibrium at {0} V")]
    Equilibrium(f64),
}

/// A [`SetupError::Invalid`] for `field`.
pub(crate) fn invalid(field: &'static str, message: impl Into<String>) -> SetupError {
    SetupError::Invalid {
        field,
        message: message.into(),
    }
}
