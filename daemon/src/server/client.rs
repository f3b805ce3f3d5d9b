//! A blocking client of `legd`'s command socket: send a [`Request`], read [`Response`]s.

use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};

use super::protocol::{Request, Response};

/// Errors talking to `legd`.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// The socket could not be reached.
    #[error(
        "connecting to legd at {path} (is it running? start it with `legd`, or use `leg run --sim` for the simulated bench in this process): {source}"
    )]
    Connect {
        /// The socket path.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// Sending or receiving failed.
    #[error("talking to legd at {path}: {source}")]
    Io {
        /// The socket path.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// The daemon sent a line that is not a response.
    #[error("legd sent an invalid response: {0}")]
    Invalid(serde_json::Error),
    /// The daemon closed the connection before answering.
    #[error("legd closed the connection before the experiment ended")]
    Closed,
}

/// A connection to `legd`.
pub struct Client {
    path: PathBuf,
    writer: UnixStream,
    reader: BufReader<UnixStream>,
}

impl Client {
    /// Connect to the socket at `path`.
    pub fn connect(path: &Path) -> Result<Self, ClientError> {
        let io = |source| ClientError::Io {
            path: path.to_owned(),
            source,
        };
        let writer = UnixStream::connect(path).map_err(|source| ClientError::Connect {
            path: path.to_owned(),
            source,
        })?;
        let reader = BufReader::new(writer.try_clone().map_err(io)?);
        Ok(Self {
            path: path.to_owned(),
            writer,
            reader,
        })
    }

    /// The socket path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Send one request.
    pub fn send(&mut self, r: &Request) -> Result<(), ClientError> {
        let mut line = serde_json::to_string(r).map_err(ClientError::Invalid)?;
        line.push('\n');
        self.writer
            .write_all(line.as_bytes())
            .map_err(|source| ClientError::Io {
                path: self.path.clone(),
                source,
            })
    }

    /// The next response; [`ClientError::Closed`] when the daemon closed the connection.
    pub fn receive(&mut self) -> Result<Response, ClientError> {
        let mut line = String::new();
        let n = self
            .reader
            .read_line(&mut line)
            .map_err(|source| ClientError::Io {
                path: self.path.clone(),
                source,
            })?;
        if n == 0 {
            return Err(ClientError::Closed);
        }
        serde_json::from_str(&line).map_err(ClientError::Invalid)
    }

    /// Send `r` and read the one response it gets.
    pub fn one_shot(path: &Path, r: &Request) -> Result<Response, ClientError> {
        let mut c = Self::connect(path)?;
        c.send(r)?;
        c.receive()
    }
}
