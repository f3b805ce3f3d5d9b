//! One module per `leg` subcommand.

pub mod sim;
