//! The command line's one error type: what went wrong, typed by where it
//! came from, printed as `fauna: <message>` with an exit status by kind
//! (2 for a usage error, as clap's own; 1 for anything else).

use bevy_fauna::gltf::GltfError;
use bevy_fauna::parts::FaunaError;
use std::fmt::Display;
use std::process::ExitCode;

/// Why a command failed.
#[derive(Debug, thiserror::Error)]
pub(crate) enum CliError {
    /// A part file or spec: located (`file:line:col: problem`).
    #[error(transparent)]
    Fauna(Box<FaunaError>),
    /// A glTF model that cannot be read or bound, named by its path.
    #[error("{path}: {source}")]
    Model {
        /// The model's path, as given.
        path: String,
        /// What is wrong with it.
        #[source]
        source: Box<GltfError>,
    },
    /// A file or folder that cannot be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The path, as given.
        path: String,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// Flags that do not go together or a value out of range (the
    /// argument parser checks the types; this, the meaning).
    #[error("{0}")]
    Usage(String),
    /// Input that parses but cannot be used (a spec naming no skin file, a
    /// clip it does not have, ...), the message naming the file.
    #[error("{0}")]
    Input(String),
    /// A run that found a defect it checks for (non-finite coordinates), or
    /// did not finish.
    #[error("{0}")]
    Failed(String),
}

impl From<FaunaError> for CliError {
    fn from(e: FaunaError) -> Self {
        Self::Fauna(Box::new(e))
    }
}

/// What every command returns.
pub(crate) type Result<T, E = CliError> = std::result::Result<T, E>;

impl CliError {
    /// For `map_err`: a glTF error on the model at `path`.
    pub(crate) fn model(path: impl Display) -> impl FnOnce(GltfError) -> Self {
        move |source| Self::Model {
            path: path.to_string(),
            source: Box::new(source),
        }
    }

    /// For `map_err`: an I/O error on `path`.
    pub(crate) fn io(path: impl Display) -> impl FnOnce(std::io::Error) -> Self {
        move |source| Self::Io {
            path: path.to_string(),
            source,
        }
    }

    /// The process's exit status for this error.
    pub(crate) fn exit_code(&self) -> ExitCode {
        match self {
            Self::Usage(_) => ExitCode::from(2),
            _ => ExitCode::FAILURE,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_name_the_path_and_usage_exits_with_2() {
        let e = CliError::io("out/x.obj")(std::io::Error::from(std::io::ErrorKind::NotFound));
        let text = e.to_string();
        assert!(text.starts_with("out/x.obj: "), "{text}");
        assert!(std::error::Error::source(&e).is_some());
        assert_eq!(
            CliError::Usage("--lod needs --herd N".into()).exit_code(),
            ExitCode::from(2)
        );
        assert_eq!(
            CliError::Failed("3 non-finite coordinates".into()).exit_code(),
            ExitCode::FAILURE
        );
    }
}
