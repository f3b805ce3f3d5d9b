//! One module per `leg` subcommand.

pub mod identify;
pub mod sim;
