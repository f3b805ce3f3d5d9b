//! The channels a viewer (Foxglove, Lichtblick) draws without project code: the leg as frame
//! transforms and a scene of its links, and the session's events and faults as log lines, all in
//! Foxglove's well-known protobuf schemas (`foxglove.FrameTransforms`, `foxglove.SceneUpdate`,
//! `foxglove.Log`).
//!
//! * [`geometry`] — [`LegGeometry`]: the frames of the leg from (q1, q2), and the scene drawn in them.
//! * [`picture`] — [`LegPicture`]: the sans-IO derivation of those messages from the session's own
//!   records, shared by the recorder (every recording) and the daemon's live endpoint.
//! * [`topic`] — [`ViewerTopic`] (names and schemas), [`ViewerMessage`], [`ViewerRecord`].
//!
//! The messages are derived, never a source: the project's own channels stay the raw data, and a
//! reader that does not know these channels skips them.

pub mod geometry;
pub mod picture;
pub mod topic;

pub use geometry::LegGeometry;
pub use picture::LegPicture;
pub use topic::{ViewerMessage, ViewerRecord, ViewerTopic};
