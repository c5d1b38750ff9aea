//! The `rummage` command-line front end (see `rummage --help`).
//!
//! Each subcommand lives in its own module under [`cli`]; the binary's
//! `main` only calls [`cli::run`].

pub mod cli;
pub mod images;
pub mod inprocess;
pub mod serve;
