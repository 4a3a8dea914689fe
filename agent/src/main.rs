//! `homeward-agent`: see the crate docs of `homeward_agent` and `--help`.

fn main() -> std::process::ExitCode {
    homeward_agent::cli::main().into()
}
