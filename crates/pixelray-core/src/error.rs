//! The one error type of the core. Every variant is a sentence a user can act on.

use thiserror::Error;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum Error {
    #[error("invalid volume: {0}")]
    InvalidVolume(String),
    #[error("invalid camera: {0}")]
    InvalidCamera(String),
    #[error("invalid parameter: {0}")]
    InvalidParameter(String),
    #[error("invalid transfer function: {0}")]
    InvalidTransferFunction(String),
    #[error("invalid PRI data: {0}")]
    InvalidPri(String),
}

pub type Result<T> = std::result::Result<T, Error>;
