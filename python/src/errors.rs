//! Rust errors as Python exceptions, with the error's own message (the text
//! the command line prints after `error: `).

use pyo3::PyErr;
use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyPermissionError, PyRuntimeError, PyValueError};
use std::error::Error;
use std::io::ErrorKind;

/// The exception of a library error: the `OSError` subclass of an I/O error
/// anywhere in its source chain (`FileNotFoundError` for a missing file),
/// else `ValueError` (the input was wrong). The message is the whole chain,
/// as the error's `Display` gives it.
pub fn value<E: Error + 'static>(e: E) -> PyErr {
    let msg = e.to_string();
    let mut cause: Option<&(dyn Error + 'static)> = Some(&e);
    while let Some(c) = cause {
        if let Some(io) = c.downcast_ref::<std::io::Error>() {
            return match io.kind() {
                ErrorKind::NotFound => PyFileNotFoundError::new_err(msg),
                ErrorKind::PermissionDenied => PyPermissionError::new_err(msg),
                _ => PyOSError::new_err(msg),
            };
        }
        cause = c.source();
    }
    PyValueError::new_err(msg)
}

/// A failure of the machinery rather than of the input (no renderer, a
/// simulator error): `RuntimeError`.
pub fn runtime(msg: impl Into<String>) -> PyErr {
    PyRuntimeError::new_err(msg.into())
}

/// `ValueError` with a message.
pub fn bad(msg: impl Into<String>) -> PyErr {
    PyValueError::new_err(msg.into())
}
