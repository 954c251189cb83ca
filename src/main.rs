//! The `pipecast` command (src/cli.rs).

fn main() -> std::process::ExitCode {
    pipecast::cli::main()
}
