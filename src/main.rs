//! The `rummage` command: one binary for every user-facing job.

fn main() -> std::process::ExitCode {
    rummage::cli::run()
}
