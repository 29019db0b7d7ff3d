//! One error type for the whole core. Every message names the place of the
//! problem (file, link, joint, argument) and the offending value.

use thiserror::Error;

/// Error of any fallible operation in the core.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum Error {
    /// A model description (URDF file, DH table) is malformed or physically invalid.
    #[error("{source_name}: {message}")]
    Model {
        /// Where the description came from (file path or e.g. `DH table 'name'`).
        source_name: String,
        /// What is wrong, naming the offending element and value.
        message: String,
    },

    /// A joint type the rigid-body core does not model.
    #[error(
        "{source_name}: joint '{joint}' has unsupported joint type '{kind}' (supported: revolute, continuous, fixed)"
    )]
    UnsupportedJoint {
        /// Where the description came from (file path or source name).
        source_name: String,
        /// Name of the joint.
        joint: String,
        /// Its joint type as written in the description (lower case).
        kind: String,
    },

    /// A numeric argument of an algorithm has the wrong size or a non-finite value.
    #[error("argument '{arg}': {message}")]
    Argument {
        /// Name of the argument.
        arg: String,
        /// What is wrong with it (expected size, offending entry).
        message: String,
    },

    /// The computation has no finite answer at this state (a singular mass
    /// matrix, inputs so large that the result overflows).
    #[error("{0}")]
    Numerical(String),

    /// No joint configuration reaches the requested pose (the reason is given).
    #[error("unreachable pose: {0}")]
    Unreachable(String),

    /// A frame name or index that the model does not have.
    #[error("unknown frame '{name}'; the model has: {available}")]
    UnknownFrame {
        /// The requested frame name, or `#index` for a frame index.
        name: String,
        /// The model's frame names (comma-separated), or its frame count.
        available: String,
    },
}

/// Result type of the core, with [`enum@Error`] as the error.
pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    pub(crate) fn model(source_name: &str, message: impl Into<String>) -> Self {
        Error::Model { source_name: source_name.to_string(), message: message.into() }
    }

    pub(crate) fn argument(arg: &str, message: impl Into<String>) -> Self {
        Error::Argument { arg: arg.to_string(), message: message.into() }
    }
}

/// Check that `values` has `expected` entries, all finite.
#[inline]
pub fn check_vector(arg: &str, values: &[f64], expected: usize) -> Result<()> {
    if values.len() != expected {
        return Err(Error::argument(arg, format!("expected shape ({expected},), got {} values", values.len())));
    }
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(Error::argument(arg, format!("entry {i} is {} (must be finite)", values[i])));
    }
    Ok(())
}
